"""How stable the model choice is, and what the runner-up model would change.

A held-out comparison (:func:`ecompass.fit.select.better`) is a statistic
near its threshold for some data: blanking two rows of a recording could
flip it and move a heading by degrees while the report claimed a fraction of
one. So every choice between two models is judged on **block-bootstrap
resamples** of the held-out time blocks (:data:`RESAMPLES` draws with
replacement of the per-block losses, fixed seed, so the same data give the
same answer):

- **Margin.** A richer model (or the alignment rotation, or the 2-D
  ellipse) is kept only if it passes the held-out test in at least
  :data:`KEEP_SHARE` of the resamples; otherwise the simpler one is kept.
- **Stability.** The share of resamples in which the same chain of tests
  ends at the chosen model is reported.
- **Disagreement.** The RMS heading difference ``D`` between the chosen
  and the runner-up model over the data enters the expected heading error,
  weighted by the share ``w`` of resamples that do not make the chosen
  choice: ``E^2 = E_param^2 + w D^2`` (the mean square error of a choice
  that is wrong with probability ``w``). A choice every resample makes adds
  nothing; a coin toss adds ``D / sqrt(2)``.
- **Never worse than none.** A calibration whose held-out dip-angle spread
  is worse than that of the raw readings (model ``none``), by more than
  :data:`DIP_WORSE_TOL`, is not applied (:func:`dip_against_none`): ``auto``
  falls back to ``none`` with a note, a model asked for is refused.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..rows import take_rows
from . import select
from .geometric import GeometricFit, Priors, Problem, Spec, pack, refine, unpack
from .robust import median

#: Block-bootstrap resamples per decision.
RESAMPLES = 400
#: Share of resamples a richer model must win to be kept (the stated margin).
KEEP_SHARE = 0.9
#: A calibration whose held-out dip spread exceeds the raw readings' by more than this
#: fraction is not applied (the paired held-out spreads differ by a few percent on noise alone).
DIP_WORSE_TOL = 0.05
#: ... and by more than this many degrees: noise-free data leave spreads of 1e-10 deg either way,
#: where the ratio means nothing (far below any real sensor's dip noise).
DIP_WORSE_FLOOR_DEG = 0.01
#: Rows with body +x within this many degrees of vertical have no useful heading (left out of the difference).
X_VERTICAL_DEG = 30.0


@dataclass
class Choice:
    """One decision between two models.

    Attributes
    ----------
    what : str
        What was decided (``model``, ``alignment``, ``2d shape``, ``fallback``).
    chosen : str
        The name of the chosen model.
    stability : float
        Share (0..1) of bootstrap resamples that make the same choice.
    runner_up : GeometricFit or None
        The other model (None when no resample chooses another).
    label : str, optional
        The runner-up's name where its model name does not tell it apart (``circle``).
    """

    what: str
    chosen: str
    stability: float
    runner_up: GeometricFit | None = None
    label: str | None = None

    @property
    def runner_up_name(self) -> str | None:
        return None if self.runner_up is None else (self.label or self.runner_up.spec.name())


def resample_blocks(nb: int, resamples: int = RESAMPLES, seed: int = 0) -> np.ndarray:
    """Block indices of the bootstrap resamples, shape ``(resamples, nb)`` (fixed seed)."""
    return np.random.default_rng(seed).integers(0, nb, size=(resamples, nb))


def passes(simple: np.ndarray, complex_: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """For each resample (rows of ``idx``), does ``complex_`` pass the held-out test of
    :func:`ecompass.fit.select.better` (``t > MIN_T`` and gain ``> MIN_GAIN``)?"""
    d = (np.asarray(simple, float) - np.asarray(complex_, float))[idx]
    tot = np.asarray(simple, float)[idx].sum(axis=1)
    if idx.shape[1] < 3:
        return np.zeros(len(idx), bool)
    se = d.std(axis=1, ddof=1) / np.sqrt(idx.shape[1])
    mean = d.mean(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, mean / se, np.where(mean > 0, np.inf, 0.0))
        gain = np.where(tot > 0, d.sum(axis=1) / tot, 0.0)
    return (t > select.MIN_T) & (gain > select.MIN_GAIN) & (tot > 0)


def pair(simple: np.ndarray, complex_: np.ndarray) -> tuple[bool, float]:
    """Keep ``complex_`` over ``simple``?  Returns ``(kept, share of resamples it wins)``."""
    share = float(np.mean(passes(simple, complex_, resample_blocks(len(simple)))))
    return share >= KEEP_SHARE, share


def chain(losses: dict, log: list) -> tuple[str, float, str | None]:
    """Choose among models ordered simple to rich by per-block held-out ``losses``.

    Each model in turn replaces the one chosen so far if it wins in at least
    :data:`KEEP_SHARE` of the resamples. The stability is the share of
    resamples in which the plain test (no margin) run along the same chain
    ends at the chosen model; the runner-up is the model most of the others
    end at.

    Returns
    -------
    chosen : str
    stability : float
    runner_up : str or None
    """
    names = list(losses)
    idx = resample_blocks(len(losses[names[0]]))
    won = {}            # passes() of each pair, simpler first: the chain and the resamples ask for the same ones

    def wins(a, b):
        if (a, b) not in won:
            won[(a, b)] = passes(losses[a], losses[b], idx)
        return won[(a, b)]
    chosen = names[0]
    for name in names[1:]:
        ok, t, gain = select.better(losses[chosen], losses[name])
        share = float(np.mean(wins(chosen, name)))
        kept = share >= KEEP_SHARE
        log.append(f"{name} against {chosen}: held-out loss {100 * gain:+.1f} % (t = {t:.1f}), better in "
                   f"{100 * share:.0f} % of {len(idx)} block-bootstrap resamples: "
                   + ("kept" if kept else f"not better beyond noise (needs {100 * KEEP_SHARE:.0f} %)"))
        if kept:
            chosen = name
    # The same chain on every resample, with the plain test.
    at = np.zeros(len(idx), int)
    for j in range(1, len(names)):
        for i in range(j):
            win = wins(names[i], names[j])
            at = np.where((at == i) & win, j, at)
    counts = np.bincount(at, minlength=len(names))
    k = names.index(chosen)
    stability = float(counts[k] / len(idx))
    others = [(counts[i], names[i]) for i in range(len(names)) if i != k and counts[i] > 0]
    runner = max(others)[1] if others else None
    return chosen, stability, runner


def heading_difference_deg(prob: Problem, a: GeometricFit, b: GeometricFit) -> float:
    """RMS heading difference (degrees) between two fits' calibrations over the samples of ``prob``.

    Rows with body +x within :data:`X_VERTICAL_DEG` of vertical are left out
    (no useful heading there).
    """
    from ..apply import apply_calibration
    from ..evaluate import wrap180
    from ..heading import heading_deg

    keep = np.abs(prob.down[:, 0]) < np.cos(np.radians(X_VERTICAL_DEG))
    if not keep.any():
        return 0.0
    d, m = take_rows(prob.down, keep), take_rows(prob.mag, keep)
    ba, ma, _ = unpack(a.p, a.spec)
    bb, mb, _ = unpack(b.p, b.spec)
    e = wrap180(heading_deg(d, apply_calibration(m, ba, ma)) - heading_deg(d, apply_calibration(m, bb, mb)))
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e ** 2))) if e.size else 0.0


def fit_none(prob: Problem, priors: Priors | None = None) -> GeometricFit | None:
    """The ``none`` model (raw readings, one gain) on ``prob``, or None where it cannot be fitted."""
    spec = Spec("none")
    n = np.linalg.norm(prob.mag, axis=1)
    k = 1.0 / float(median(n))
    c = prob.mag * k
    mu = float(median(np.einsum("ij,ij->i", prob.down, c)[prob.use_dip] / n[prob.use_dip] / k)) \
        if prob.use_dip.any() else 0.5
    try:
        return refine(prob, spec, pack(np.zeros(3), np.eye(3) * k, mu, spec), priors)
    except (ValueError, np.linalg.LinAlgError):
        return None


def dip_against_none(prob: Problem, fit: GeometricFit, none: GeometricFit,
                     priors: Priors | None = None) -> tuple[float, float]:
    """Held-out RMS dip-angle residual (degrees) of ``fit`` and of ``none`` on the same samples.

    Both are scored on the samples that both keep (their outlier decisions
    intersected), with common noise scales, so neither looks better by
    rejecting more.
    """
    in1 = fit.inlier1 & none.inlier1
    in2 = fit.inlier2 & none.inlier2
    s1 = min(fit.sigma1, none.sigma1)
    s2 = min(fit.sigma2, none.sigma2)
    a = select.held_out(prob, _with_inliers(fit, in1, in2), s1, s2, priors)
    z = select.held_out(prob, _with_inliers(none, in1, in2), s1, s2, priors)
    return a.dip_rms_deg, z.dip_rms_deg


def _with_inliers(fit: GeometricFit, in1: np.ndarray, in2: np.ndarray) -> GeometricFit:
    """``fit`` with other inlier rows; its held-out refits are kept for reuse where the rows are
    the same (often: ``fit`` rejects all that ``none`` rejects), a copy so the original's stay."""
    out = replace(fit, inlier1=in1, inlier2=in2)
    out.refits = dict(fit.refits)
    return out
