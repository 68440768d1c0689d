"""At calibrate time, with a gyro in the recording: rank the candidate models by the gyro check.

The fit chooses among the nested 3-D models (``none``, ``offset``,
``diagonal``, ``full``) by held-out ``|m|`` and dip-angle consistency. Both
can prefer a model whose soft iron is really the indoor field's variation
from place to place, which turns the field's direction and the heading
(:mod:`ecompass.calibration_gyro_check`). The gyro is a witness the fit never
saw: each determined candidate's calibrated field is rotated into the earth
frame by VQF's 6-D (gyro + accelerometer) orientation, and the RMS of its
azimuth about a 10 s moving mean (:func:`ecompass.calibration_gyro_check.azimuth_residual_deg`)
is the heading error that candidate leaves. The candidate with the lowest
scatter replaces the fit's choice when it is lower by the margin the
heading's gyro check asks for (:data:`ecompass.calibration_gyro_check.MIN_IMPROVEMENT`)
and wins the fit's own test of a decision on block-bootstrap resamples of
10 s time blocks (:func:`ecompass.fit.choice.passes`, in
:data:`ecompass.fit.choice.KEEP_SHARE` of them); that share is the
decision's stability, as for the fit's choices.

Without a gyro nothing here runs: the fit's choice stands.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .calibration_gyro_check import MIN_IMPROVEMENT, WINDOW_S, azimuth_residual_deg, horizontal_rows

#: Least blocks of :data:`WINDOW_S` seconds among the fitted rows for the gyro to rank the models
#: (the block bootstrap of a handful of blocks decides nothing).
MIN_BLOCKS = 8


@dataclass
class GyroScorer:
    """Azimuth scatter (degrees RMS) of a calibration's field against the gyro's rotation.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    q6 : numpy.ndarray, shape (N, 4)
        Gyro + accelerometer orientation at the valid rows of the recording (ENU, scalar first).
    mag : numpy.ndarray, shape (N, 3)
        The raw field at those rows, Gauss.
    fitted : numpy.ndarray of bool, shape (N,)
        The rows the calibration is fitted on (the chosen segments).
    window : int
        Rows in the moving mean (:data:`ecompass.calibration_gyro_check.WINDOW_S`).
    messages : list of str
        The gyro conventions found.
    rows : tuple, optional
        :func:`ecompass.calibration_gyro_check.horizontal_rows` of ``q6``, computed on the first call.
    """

    t: np.ndarray
    q6: np.ndarray
    mag: np.ndarray
    fitted: np.ndarray
    window: int
    messages: list
    rows: tuple | None = None

    def __call__(self, offset: np.ndarray, matrix: np.ndarray) -> tuple[float, np.ndarray]:
        """Scatter of ``matrix @ (m - offset)`` (Gauss, any scale) on the fitted rows.

        Returns
        -------
        rms : float
            Degrees RMS over the fitted rows.
        blocks : numpy.ndarray
            Mean square per :data:`ecompass.calibration_gyro_check.WINDOW_S` block of time, deg^2
            (the blocks the decision is resampled on).
        """
        cal = (self.mag - np.asarray(offset, float)) @ np.asarray(matrix, float).T
        if self.rows is None:
            # The rotation's horizontal rows once: every candidate is scored on the same orientation.
            self.rows = horizontal_rows(self.q6)
        r = azimuth_residual_deg(self.q6, cal, self.fitted, self.window, self.rows)
        ok = np.isfinite(r)
        if not ok.any():
            return float("nan"), np.zeros(0)
        r2 = r[ok] ** 2
        block = np.floor((self.t[ok] - self.t[ok][0]) / WINDOW_S).astype(int)
        counts = np.bincount(block)
        sums = np.bincount(block, weights=r2)
        return float(np.sqrt(r2.mean())), sums[counts > 0] / counts[counts > 0]


def gyro_scorer(t, down, mag, gyro, fitted, units: str | None = "auto"):
    """A :class:`GyroScorer` for one recording, or ``(None, reason)`` when the gyro cannot be used.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds (the recording's valid rows, in time order).
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    mag : numpy.ndarray, shape (N, 3)
        Raw field, body axes, Gauss.
    gyro : numpy.ndarray, shape (N, 3)
        Body rates after the accelerometer's axis map, the file's units.
    fitted : numpy.ndarray of bool, shape (N,)
        Rows the calibration is fitted on.
    units : {"auto", "rad/s", "deg/s"}, optional

    Returns
    -------
    scorer : GyroScorer or None
    reason : str
        Why there is no scorer (empty when there is one).
    """
    import importlib.util

    from .calibration_gyro_check import gyro_orientation
    from .errors import UserError
    from .fit.robust import robust_algebraic_fit
    from .gyro_conventions import resolve_gyro

    if importlib.util.find_spec("vqf") is None:
        return None, "the vqf package is not installed (pip install 'ecompass[fusion]')"
    t = np.asarray(t, float)
    if len(t) < 3 or not np.all(np.diff(t) > 0):
        return None, "the rows have no increasing time stamps"
    dt = np.diff(t)
    if dt.max() > 10.0 * float(np.median(dt)):
        # A thinned long log (calibrate_stream) keeps short runs of rows: the rate cannot be integrated over its gaps.
        return None, (f"the rows are not evenly spaced in time (a gap of {dt.max():.3g} s against a median step of "
                      f"{float(np.median(dt)):.3g} s), so the gyro cannot be integrated over them")
    fitted = np.asarray(fitted, bool)
    blocks = np.unique(np.floor((t[fitted] - t[fitted][0]) / WINDOW_S)).size if fitted.any() else 0
    if blocks < MIN_BLOCKS:
        return None, (f"the calibrated rows cover {blocks} blocks of {WINDOW_S:.0f} s, fewer than the "
                      f"{MIN_BLOCKS} that a ranking needs")
    # The gyro's units are found against the accelerometer/magnetometer rotation, which wants the
    # hard iron out of the field: a quick algebraic fit is enough for that.
    quick = robust_algebraic_fit(mag[fitted], "full")
    field = mag if quick is None else (mag - quick[0]) @ quick[1].T
    try:
        g, info = resolve_gyro(t, down, field, gyro, units=units, offset="off")
    except UserError as e:
        return None, str(e)
    ok = np.all(np.isfinite(g), axis=1)
    if not ok.all():
        g = np.where(ok[:, None], g, 0.0)
    ts = float(np.median(np.diff(t)))
    window = max(3, int(round(WINDOW_S / ts)))
    q6 = gyro_orientation(t, down, g)
    return GyroScorer(t, q6, np.asarray(mag, float), np.asarray(fitted, bool), window, list(info.messages)), ""


def rank(scores: dict, fit_choice: str) -> tuple[str, float | None, dict, str]:
    """The fit's choice, unless the gyro clearly prefers another candidate.

    The candidate with the lowest scatter replaces the fit's choice when its scatter is below
    :data:`ecompass.calibration_gyro_check.MIN_IMPROVEMENT` of the fit choice's and it wins the
    held-out test (:func:`ecompass.fit.choice.passes`) in :data:`ecompass.fit.choice.KEEP_SHARE` of
    the block-bootstrap resamples of the per-block mean squares. ``none`` is among the candidates,
    so this is also the test against no calibration.

    Parameters
    ----------
    scores : dict
        Model name -> ``(rms_deg, per_block_mean_square)`` from a :class:`GyroScorer` (the determined
        candidates).
    fit_choice : str
        The model the fit chose.

    Returns
    -------
    used : str
        The model to use.
    stability : float or None
        Where the gyro overrules the fit: the share of resamples its preferred model wins; None
        where the fit's choice stands (its own stability holds).
    record : dict
        ``scatter_deg``, ``fit_choice``, ``preferred``, ``used``, ``ratio`` (preferred's scatter over
        the fit choice's), ``share`` (resamples the preferred model wins), ``min_improvement``,
        ``keep_share``, ``window_s``: what the calibration file keeps.
    line : str
        What was measured and decided, for the report.
    """
    from .fit import choice

    scatter = {k: float(v[0]) for k, v in scores.items()}
    finite = {k: v for k, v in scatter.items() if np.isfinite(v)}
    preferred = min(finite, key=finite.get) if finite else fit_choice
    base = finite.get(fit_choice, float("nan"))
    ratio = finite[preferred] / base if finite and np.isfinite(base) and base > 0 else float("nan")
    share = 0.0
    if preferred != fit_choice and np.isfinite(ratio):
        a, b = scores[fit_choice][1], scores[preferred][1]
        if len(a) == len(b) and len(a) >= 3:
            share = float(np.mean(choice.passes(a, b, choice.resample_blocks(len(a)))))
    switch = bool(preferred != fit_choice and np.isfinite(ratio) and ratio < MIN_IMPROVEMENT
                  and share >= choice.KEEP_SHARE)
    used = preferred if switch else fit_choice
    record = {"scatter_deg": scatter, "fit_choice": fit_choice, "preferred": preferred, "used": used,
              "ratio": float(ratio), "share": share, "min_improvement": MIN_IMPROVEMENT,
              "keep_share": choice.KEEP_SHARE, "window_s": WINDOW_S}
    each = ", ".join(f"{k} {v:.2f}" for k, v in scatter.items())
    line = (f"model (gyro): the field's earth-frame azimuth, held against the gyro's rotation, scatters "
            f"{each} deg RMS ({WINDOW_S:.0f} s windows); ")
    if preferred == fit_choice:
        line += f"the gyro prefers the fit's choice, {fit_choice}"
    else:
        line += (f"the gyro prefers {preferred} to the fit's {fit_choice}: {100 * (1 - ratio):.0f} % less "
                 f"scatter, lower in {100 * share:.0f} % of {choice.RESAMPLES} block-bootstrap resamples of "
                 f"{WINDOW_S:.0f} s blocks; ")
        if switch:
            # A model asked for is judged against none by this same rule (against_none): it is refused.
            line += f"{preferred} is used" + ("" if fit_choice == "none" else
                                              f" (--model {fit_choice} is refused by the same test)"
                                              if preferred == "none" else
                                              f" (--model {fit_choice} gives the fit's choice)")
        else:
            line += (f"{fit_choice} is kept (overruling the fit takes {100 * (1 - MIN_IMPROVEMENT):.0f} % less "
                     f"scatter in {100 * choice.KEEP_SHARE:.0f} % of the resamples)")
    return used, (share if switch else None), record, line


def against_none(scores: dict, asked: str) -> tuple[bool, dict, str]:
    """Judge a model the user asked for (``--model``) against no calibration by the gyro, as ``auto`` is.

    The same rule as :func:`rank`, with the asked-for model in the fit choice's place: ``none`` overrules
    it (and the model is refused) only where ``none``'s scatter is below
    :data:`ecompass.calibration_gyro_check.MIN_IMPROVEMENT` of the model's and it is lower in
    :data:`ecompass.fit.choice.KEEP_SHARE` of the block-bootstrap resamples.

    Parameters
    ----------
    scores : dict
        ``{"none": (rms_deg, blocks), asked: (rms_deg, blocks)}`` from a :class:`GyroScorer` (deg, deg^2).
    asked : str
        The asked-for model's name (with ``+align`` where the alignment was applied).

    Returns
    -------
    refuse : bool
        True where the gyro shows the model makes the heading worse than the raw readings.
    record : dict
        As :func:`rank`'s, with ``asked_for`` (the model) and ``witness`` ("gyro").
    line : str
        What was measured and decided, for the report.
    """
    from .fit import choice

    used, _, record, _ = rank(scores, asked)
    refuse = used == "none"
    record.update(asked_for=asked, witness="gyro")
    sc = record["scatter_deg"]
    line = (f"model (gyro): --model {asked.split('+')[0]} against no calibration: the field's earth-frame "
            f"azimuth, held against the gyro's rotation, scatters {sc[asked]:.2f} deg RMS with {asked}, {sc['none']:.2f} raw "
            f"({WINDOW_S:.0f} s windows); ")
    if record["preferred"] == asked:
        line += f"{asked} makes the field agree better with the gyro: kept"
    else:
        line += (f"the raw readings scatter {100 * (1 - record['ratio']):.0f} % less, lower in "
                 f"{100 * record['share']:.0f} % of {choice.RESAMPLES} block-bootstrap resamples; ")
        line += (f"{asked} makes the heading worse" if refuse else
                 f"{asked} is kept (refusing it takes {100 * (1 - MIN_IMPROVEMENT):.0f} % less scatter in "
                 f"{100 * choice.KEEP_SHARE:.0f} % of the resamples)")
    return refuse, record, line
