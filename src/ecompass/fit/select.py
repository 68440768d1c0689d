"""Choose the parameters the data can determine.

Three tests, in order:

1. **Determined.** A model is a candidate only if its parameter covariance
   leaves an expected heading error (at 30 deg tilt, from the parameter
   uncertainty alone) below :data:`DETERMINED_DEG`.
2. **Held out.** A more complex candidate replaces a simpler one only if it
   lowers the residual on held-out samples: the samples are cut into short
   blocks in time, every fifth block is held out in turn, and the paired
   per-block differences must be clearly positive (``t > 2.5``) and at
   least :data:`MIN_GAIN` of the held-out loss.
3. **Alignment.** The rotation is kept only if it lowers the held-out
   *dip-angle* spread by more than its noise in the same way.

Blocks in time, not single samples, are held out, because neighbouring
samples of a real recording share their errors; holding out single samples
would let a model fit those shared errors and look better than it is.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import rows_kernel
from .geometric import GeometricFit, Priors, Problem, refit, residual_parts
from .uncertainty import expected_heading_error, heading_sensitivities

#: Largest expected heading error from parameter uncertainty (30 deg tilt) for a determined model.
DETERMINED_DEG = 1.0
#: Smallest relative held-out improvement that counts.
MIN_GAIN = 0.01
#: Paired t statistic a held-out improvement must exceed.
MIN_T = 2.5
FOLDS = 5


def block_folds(n: int, folds: int = FOLDS, blocks: int = 60) -> np.ndarray:
    """Fold number (0..folds-1) of each of ``n`` time-ordered samples, by interleaved blocks."""
    size = max(1, int(np.ceil(n / blocks)))
    return (np.arange(n) // size) % folds


def block_ids(n: int, blocks: int = 60) -> np.ndarray:
    size = max(1, int(np.ceil(n / blocks)))
    return np.arange(n) // size


def _same_mask(a: np.ndarray, b: np.ndarray) -> bool:
    """The same inlier rows: the refit on them is the same, bit for bit."""
    return a is b or (a.shape == b.shape and bool(np.array_equal(a, b)))


def _huber(u: np.ndarray, c: float = 2.5) -> np.ndarray:
    a = np.abs(u)
    return np.where(a <= c, 0.5 * a * a, c * (a - 0.5 * c))


@dataclass
class HeldOut:
    """Held-out losses per time block for one model."""

    loss1: np.ndarray      # per-block magnitude loss
    loss2: np.ndarray      # per-block dip loss
    dip_rms_deg: float     # held-out RMS dip-angle residual, degrees

    @property
    def total(self) -> np.ndarray:
        return self.loss1 + self.loss2


def held_out(prob: Problem, fit: GeometricFit, scale1: float, scale2: float,
             priors: Priors | None = None, folds: int = FOLDS) -> HeldOut:
    """Refit ``fit.spec`` with each fold held out and score the held-out samples.

    Each refit starts from ``fit`` and keeps its outlier decisions (rejected
    samples are neither fitted nor scored), so it is an ordinary
    least-squares refit and cheap.

    Parameters
    ----------
    scale1, scale2 : float
        Common noise scales for all models being compared (dimensionless).
    """
    n = len(prob.mag)
    layout = prob.cache.get(("folds", folds))
    if layout is None:
        fold = block_folds(n, folds)
        blk = block_ids(n)
        tests = [fold == k for k in range(folds)]
        # The test rows of each fold, gathered once per problem (their kernel rows are kept with them).
        layout = (blk.max() + 1, tests, [prob.subset(np.flatnonzero(t)) for t in tests], [blk[t] for t in tests])
        prob.cache[("folds", folds)] = layout
    nb, tests, test_probs, test_blocks = layout
    l1 = np.zeros(nb)
    l2 = np.zeros(nb)
    dip_sq = []
    start = None
    for k in range(folds):
        test = tests[k]
        # The refit does not depend on the scales, so a model compared twice is refitted once.
        hit = fit.refits.get((folds, k))
        same = (hit is not None and hit[0] is prob and hit[1] is priors
                and _same_mask(hit[2], fit.inlier1) and _same_mask(hit[3], fit.inlier2))
        p = hit[4] if same else None
        if p is None:
            # Fitted on the other folds' inlier rows, the dip on those of them the fit keeps for it.
            train = ~test & fit.inlier1
            rows = np.flatnonzero(train)
            dip_rows = np.flatnonzero(train & prob.use_dip & fit.inlier2)
            if start is None and rows_kernel.available():
                start = residual_parts(fit.p, fit.spec, prob)
            try:
                p = refit(prob, rows, dip_rows, fit.spec, fit.p, priors, max_nfev=50, start=start)
            except (ValueError, np.linalg.LinAlgError):
                p = fit.p
            fit.refits[(folds, k)] = (prob, priors, fit.inlier1, fit.inlier2, p)
        tp = test_probs[k]
        r1, r2 = residual_parts(p, fit.spec, tp)
        ok1 = fit.inlier1[test]
        ok2 = fit.inlier2[test] & tp.use_dip
        tb = test_blocks[k]
        np.add.at(l1, tb[ok1], _huber(r1[ok1] / scale1))
        np.add.at(l2, tb[ok2], _huber(r2[ok2] / scale2))
        dip_sq.append(np.degrees(r2[ok2]) ** 2)        # r2 is the dip-angle residual, radians
    d = np.concatenate(dip_sq) if dip_sq else np.zeros(0)
    return HeldOut(l1, l2, float(np.sqrt(np.mean(d))) if d.size else float("nan"))


def better(simple: np.ndarray, complex_: np.ndarray) -> tuple[bool, float, float]:
    """Is ``complex_`` clearly better on held-out blocks?  Returns (verdict, t, relative gain)."""
    d = simple - complex_
    tot = float(np.sum(simple))
    if len(d) < 3 or tot <= 0:
        return False, 0.0, 0.0
    se = float(np.std(d, ddof=1) / np.sqrt(len(d)))
    t = float(np.mean(d) / se) if se > 0 else (np.inf if np.mean(d) > 0 else 0.0)
    gain = float(np.sum(d) / tot)
    return (t > MIN_T and gain > MIN_GAIN), t, gain


def heading_uncertainty(fit: GeometricFit, inflation: float = 1.0) -> tuple[float, float]:
    """Expected heading error (degrees) from parameter uncertainty, level and at 30 deg tilt."""
    cov = fit.cov * inflation
    # The sensitivities are kept with the fit: its uncertainty is asked for more than once (the
    # candidates' table, then inflated for the report).
    key = np.asarray(fit.p, float).tobytes()
    sens = fit.sensitivity.get(key)
    if sens is None:
        sens = fit.sensitivity[key] = heading_sensitivities(fit.p, fit.spec, (0.0, 30.0))
    return (expected_heading_error(fit.p, fit.spec, cov, 0.0, sens[0]),
            expected_heading_error(fit.p, fit.spec, cov, 30.0, sens[1]))
