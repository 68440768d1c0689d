"""The public entry point :func:`fit_calibration`: checks, the choice between
the 3-D and 2-D paths, the refusals, and the final statistics over all samples."""
from __future__ import annotations

import numpy as np

from ..apply import apply_calibration
from ..blas import one_blas_thread
from ..errors import UserError
from ..coverage import heading_coverage
from ..rows import take_rows
from . import choice, select
from .ellipsoid import CHUNK
from .fit2d import _fit_2d
from .fit3d import _fit_3d
from .geometric import Priors, Problem, gain, residual_parts, unpack
from .planar import level_rotation, note_2d_fit, tilt_deg
from .residual import _inflation, _norm_residual_pct, residual_pct
from .result import CalibrationRefused, FitResult, _final_matrix, _polar
from .robust import REJECT_SIGMA
from .samples import MAX_FIT, thin_rows, valid_rows
from .static import orientation_mask, static_mask, unit_down
from .uncertainty import noise_heading_error, z_offset_sensitivity

from ..names import ALIGN, MODELS  # noqa: E402,F401 (the command line reads them without loading the fit)
MIN_SAMPLES = {"offset": 4, "diagonal": 7, "full": 10, "2d": 6, "note-2d": 3, "auto": 4}
#: Quasi-static tilts (95th percentile, degrees) below which data count as planar.
PLANAR_TILT_DEG = 12.0
#: Least heading coverage (degrees of azimuth of the horizontal field) for a 2-D fit.
MIN_AZIMUTH_DEG = 90.0
#: Above this expected heading error (degrees, at level) an explicitly asked-for
#: model is refused rather than written.
REFUSE_DEG = 5.0
#: Residual (RMS of |m_cal| - mean, % of the mean) beyond which the data are refused.
#: Real calibrated logs leave 1-5 %; ArduPilot and MotionCal reject above about 3.5-5 %.
MAX_RESIDUAL_PCT = 15.0


@one_blas_thread
def fit_calibration(down: np.ndarray, mag: np.ndarray, model: str = "auto",
                    field_strength: float | None = None, inclination_deg: float | None = None,
                    align: str = "auto", gyro: np.ndarray | None = None,
                    max_fit: int = MAX_FIT, assess: bool = True, algebraic=None,
                    gyro_score=None) -> FitResult:
    """Fit a calibration.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss, body axes.
    model : {"auto", "offset", "diagonal", "full", "2d", "note-2d"}
    field_strength : float, optional
        Known field strength, Gauss: ``M`` is scaled so ``|m_cal|`` equals it,
        and the ``2d`` model uses it for the z offset.
    inclination_deg : float, optional
        Known inclination, degrees, positive down (``2d`` z offset; checked
        against the fitted dip otherwise).
    align : {"auto", "on", "off"}
        Magnetometer-to-accelerometer rotation.
    gyro : numpy.ndarray, shape (N, 3), optional
        Body rates, rad/s (sharpens the quasi-static gate of the dip residual and the
        alignment; planarity and coverage take every sample near 1 g, see
        :func:`ecompass.fit.static.orientation_mask`).
    max_fit : int
        Samples in the nonlinear fits (thinned in time beyond this).
    assess : bool
        Compute the quality report (:func:`ecompass.quality.assess`).
    algebraic : callable, optional
        ``algebraic(model) -> (offset, M)`` or None, Gauss and 1/Gauss: the 3-D fits' algebraic start
        when it was computed elsewhere (over every sample of a file read in chunks, while ``mag`` holds
        a thinned set of it); default: the algebraic fit of ``mag``.
    gyro_score : ecompass.calibration_gyro_ranking.GyroScorer, optional
        With ``model="auto"`` on 3-D data, ranks the determined models by how well each makes the
        field agree with the gyro (:mod:`ecompass.calibration_gyro_ranking`); with a 3-D model asked
        for, judges it against ``none`` by the same rule instead of the dip test. What it measured is
        ``details["gyro_model_check"]``.

    Returns
    -------
    FitResult

    Raises
    ------
    CalibrationRefused
        When the data do not determine any model (or the one asked for).
    """
    if model not in MODELS:
        raise UserError(f"--model {model!r}: use one of {'|'.join(MODELS)}")
    if align not in ALIGN:
        raise UserError(f"--align {align!r}: use one of {'|'.join(ALIGN)}")
    down = np.asarray(down, float)
    mag = np.asarray(mag, float)
    ok = valid_rows(down, mag)
    ok = np.flatnonzero(ok)
    down, mag = take_rows(down, ok), take_rows(mag, ok)
    gyro = None if gyro is None else take_rows(np.asarray(gyro, float), ok)
    n = len(mag)
    need = MIN_SAMPLES[model] * 3
    if n < need:
        raise CalibrationRefused(f"only {n} usable samples", [
            f"samples: the {model} model needs at least {need}; record more samples while turning the sensor"])
    priors = Priors(inclination_deg=inclination_deg, field_g=field_strength)
    before = residual_pct(mag)
    if model == "note-2d":
        b, m, details = note_2d_fit(down, mag)
        cal = apply_calibration(mag, b, m)
        if field_strength:
            m = m * field_strength / np.linalg.norm(cal, axis=1).mean()
            cal = apply_calibration(mag, b, m)
        res = FitResult("note-2d", b, m, float(np.linalg.norm(cal, axis=1).mean()), residual_pct(cal),
                        before, n, 0, False, dict(details, selection=["note-2d: the application note's method"]))
        if assess:
            from ..quality import assess as _assess
            res.quality = _assess(down, mag, res, gyro=gyro, priors=priors)
        return res

    qs = static_mask(down, gyro)
    # Which orientations were visited needs no still sensor (a hand-turned log tilts while it turns).
    vis = orientation_mask(down) if gyro is not None else qs
    rows = thin_rows(n, max_fit)
    prob = Problem(take_rows(mag, rows), unit_down(take_rows(down, rows)), qs[rows])
    log = []
    dq = take_rows(down, vis) if np.count_nonzero(vis) >= 10 else down
    dq = dq[::max(1, len(dq) // 20000)]
    tilts = tilt_deg(dq, level_rotation(dq))
    tilt95 = float(np.percentile(tilts, 95))
    planar = tilt95 < PLANAR_TILT_DEG
    still_tilt95 = None
    if vis is not qs and np.count_nonzero(qs) >= 10:
        # The gyro's still samples may all be level rests: then they cannot determine an alignment.
        ds = take_rows(down, qs)[::max(1, np.count_nonzero(qs) // 20000)]
        still_tilt95 = float(np.percentile(tilt_deg(ds, level_rotation(ds)), 95))
    details = {"tilt95_deg": tilt95, "static_samples": int(np.count_nonzero(qs)), "fit_samples": int(len(rows))}
    if vis is not qs:
        details["orientation_samples"] = int(np.count_nonzero(vis))
        details["static_tilt95_deg"] = still_tilt95
    fit = None
    table = {}
    infl = 1.0
    refusal = []
    choices = []
    if model in ("offset", "diagonal", "full") and planar:
        refusal.append(f"coverage: the tilts stay within {tilt95:.1f} deg of level (95th percentile), which "
                       f"cannot determine the 3-D {model} model; use --model 2d (or auto), or tilt the "
                       "sensor through large angles")
        raise _refuse(down, mag, vis, f"cannot fit the {model} model", refusal, planar, None, tilt95)
    if model in ("offset", "diagonal", "full") or (model == "auto" and not planar):
        models = ("none", "offset", "diagonal", "full") if model == "auto" else (model,)
        gyro_record = {}
        fit, table, infl = _fit_3d(mag, prob, models, align, priors, log, choices, still_tilt95, algebraic,
                                   gyro_score if model == "auto" else None, gyro_record)
        if gyro_record:
            details["gyro_model_check"] = gyro_record
        if model == "auto":
            for name, (e0, e30, det) in table.items():
                log.insert(0, f"{name}: expected heading error from parameter uncertainty {e0:.2f} deg level, "
                              f"{e30:.2f} deg at 30 deg tilt (independent samples): {'determined' if det else 'NOT determined'}")
            if fit is None:
                log.append("no 3-D model is determined by these data (coverage); trying 2d")
        elif fit is not None and table.get(fit.spec.name(), (0, 0))[0] > REFUSE_DEG:
            e0 = table[fit.spec.name()][0]
            refusal.append(f"coverage: the {model} model is not determined by these data (expected heading "
                           f"error {e0:.0f} deg at level)")
            fit = None
        if fit is None and model != "auto":
            raise _refuse(down, mag, vis, f"cannot fit the {model} model", refusal, planar, None, tilt95)
        if model != "auto" and gyro_score is not None:
            _gyro_against_none(fit, gyro_score, details, log)
    elif model == "2d":
        log.append("2d model (--model 2d)")
    else:
        log.append(f"tilts within {tilt95:.1f} deg of level (95th percentile): planar data, 2d model")
    if fit is None:
        if vis is not qs:
            # A planar vehicle shows its z offset only in the tilts it takes while turning: the 2-D model
            # takes every sample near 1 g, as it does without a gyro.
            prob = Problem(take_rows(mag, rows), unit_down(take_rows(down, rows)), vis[rows])
        if align == "on":
            log.append("alignment: not fitted for the 2d model (level turns cannot tell a rotation about "
                       "the vertical from a heading offset)")
        fit, info = _fit_2d(down, mag, vis, prob, priors, log, rows, choices)
        if fit is None:
            raise _refuse(down, mag, vis, "cannot calibrate these data", refusal, planar, None, tilt95)
        infl = _inflation(np.where(fit.inlier1, residual_parts(fit.p, fit.spec, prob)[0], np.nan))
        e0, e30 = select.heading_uncertainty(fit)
        table["2d"] = (e0, e30, e0 <= select.DETERMINED_DEG)
        b2, m2, _ = unpack(fit.p, fit.spec)
        az, counted, _ = heading_coverage(down, [mag, apply_calibration(mag, b2, m2)], vis)
        if az < MIN_AZIMUTH_DEG:
            refusal.append(f"coverage: a 2-D calibration needs the heading to turn through at least "
                           f"{MIN_AZIMUTH_DEG:.0f} deg (a full circle for a good one); these data turn through "
                           f"{az:.0f} deg (azimuth of the horizontal field, {counted})")
        elif e0 > select.DETERMINED_DEG:
            refusal.append(f"coverage: not even the 2d model is determined (the parameter uncertainty "
                           f"leaves {e0:.1f} deg of heading error at level)")
        if az < MIN_AZIMUTH_DEG or e0 > select.DETERMINED_DEG:
            raise _refuse(down, mag, vis, "cannot calibrate these data", refusal, planar, fit, tilt95)
    if "none" in (details.get("gyro_model_check") or {}).get("scatter_deg", {}):
        # The gyro compared every determined model with none on the heading error itself (a dip test on
        # the gyro's still samples, often one rest orientation, is the weaker witness).
        log.append(f"against no calibration: judged by the gyro (model (gyro) above): {fit.spec.name()}")
    else:
        fit, choices = _never_worse_than_none(prob, fit, model, priors, log, choices)
    if fit.spec.model == "none" and "none" not in table:
        table["none"] = (*select.heading_uncertainty(fit), True)
    # Every sample: residual and rejection count.
    b, mn, mu = unpack(fit.p, fit.spec)
    mout = _final_matrix(mn, fit.spec.model, field_strength)
    r_all = np.empty(n)
    norms = np.empty(n)
    for i in range(0, n, CHUNK):          # magnitude residual only: no gravity needed
        mc = mag[i:i + CHUNK]
        r_all[i:i + CHUNK] = residual_parts(fit.p, fit.spec, Problem(mc, mc, np.zeros(len(mc), bool)))[0]
        norms[i:i + CHUNK] = np.linalg.norm(apply_calibration(mc, b, mout), axis=1)
    inl = np.abs(r_all) < REJECT_SIGMA * fit.sigma1
    norms = norms[inl]
    e0, e30 = select.heading_uncertainty(fit, infl)
    stab = _choice_details(prob, fit, choices, log)
    e0, e30 = float(np.hypot(e0, stab["disagreement_deg"])), float(np.hypot(e30, stab["disagreement_deg"]))
    bound = _identity_bound(fit, table, e0, e30)
    if bound is not None:
        # The identity's own parameter uncertainty is zero, but an offset these data cannot resolve would go
        # unseen: the identity is only as good as the offset fit's resolution.
        e0, e30 = bound["level_deg"], bound["tilt30_deg"]
        details["identity_bound"] = bound
        log.append(f"none: expected error {e0:.2f} deg level, {e30:.2f} deg at 30 deg tilt, with the "
                   f"{bound['from']} fit's parameter uncertainty ({bound['uncertainty_level_deg']:.2f} deg level) "
                   "added in quadrature (an offset within it would not show in these data)"
                   + ("" if bound["determined"] else f" and its heading difference to the raw readings "
                      f"({bound['difference_deg']:.2f} deg RMS): the {bound['from']} model is NOT determined, "
                      "so the identity is kept for want of data, not shown to be right"))
    details.update({
        "model_choice": stab,
        "selection": log,
        "candidates": {k: {"heading_error_level_deg": v[0], "heading_error_30deg_deg": v[1], "determined": v[2]}
                       for k, v in table.items()},
        "inflation": infl,
        "dip_deg": float(np.degrees(np.arcsin(np.clip(mu, -1, 1)))),
        "sigma_field_g": fit.sigma1,
        "sigma_field_rel": fit.sigma1 * gain(mn),
        "sigma_dip": fit.sigma2,
        "heading_error_level_deg": e0,
        "heading_error_30deg_deg": e30,
        "heading_noise_deg": noise_heading_error(fit.sigma1 * gain(mn), mu),
        "aligned": fit.spec.align,
    })
    details.update({k: v for k, v in fit.extra.items()})
    if fit.spec.align:
        from scipy.spatial.transform import Rotation

        r, s = _polar(mout)
        details["alignment_rotation"] = r
        details["alignment_deg"] = float(np.degrees(np.linalg.norm(Rotation.from_matrix(r).as_rotvec())))
        details["soft_iron_symmetric"] = s
    if fit.spec.model == "2d":
        details["level_rotation"] = fit.spec.level
        details["z_offset_held_g"] = fit.spec.bz
        details["z_heading_deg_per_0.01G_at_30deg"] = z_offset_sensitivity(fit.p, fit.spec, 30.0, 0.01)
        details["soft2d"] = fit.spec.soft2d
    res = FitResult(fit.spec.model, np.asarray(b, float), np.asarray(mout, float),
                    float(norms.mean()), _norm_residual_pct(norms), before, n,
                    int(n - np.count_nonzero(inl)), fit.spec.align, details, {}, fit)
    if res.residual_pct > MAX_RESIDUAL_PCT:
        # No calibration of a magnetometer in a steady field leaves this much: the data are something else.
        raise _refuse(down, mag, vis, "cannot calibrate these data", [
            f"residual: the field magnitude still varies by {res.residual_pct:.0f} % after the best fit "
            f"({res.model}); a magnetometer in a steady field varies by a few percent at most: check that "
            "the columns are the magnetometer's (and --mag-axes, --mag-units), and that nothing magnetic "
            "moved near the sensor during the recording"], planar, fit, tilt95)
    if assess:
        from ..quality import assess as _assess
        res.quality = _assess(down, mag, res, gyro=gyro, priors=priors, static=qs, orientation=vis)
    return res


def _gyro_against_none(fit, gyro_score, details, log) -> None:
    """Judge the asked-for 3-D ``fit`` against ``none`` by the gyro, as ``auto``'s ranking does
    (:func:`ecompass.calibration_gyro_ranking.against_none`); raises :class:`CalibrationRefused` where the
    gyro shows it makes the heading worse. Where the gyro scores nothing finite, the dip test judges."""
    from ..calibration_gyro_ranking import against_none

    name = fit.spec.name()
    b, mn, _ = unpack(fit.p, fit.spec)
    scores = {"none": gyro_score(np.zeros(3), np.eye(3)), name: gyro_score(b, mn)}
    if not all(np.isfinite(v[0]) for v in scores.values()):
        log.append("against no calibration: the gyro scored no finite azimuth scatter; the dip test judges")
        return
    refuse, record, line = against_none(scores, name)
    log.append(line)
    details["gyro_model_check"] = dict(record, line=line)
    if refuse:
        raise CalibrationRefused(f"the {fit.spec.model} calibration would make these data worse",
                                 [f"gyro: {line.split(': ', 1)[1]}; use --model auto (it then keeps the raw "
                                  "readings) or record again away from steel, turning slowly"])


def _never_worse_than_none(prob, fit, model, priors, log, choices):
    """Fall back to ``none`` (``auto``) or refuse (a model asked for) when ``fit`` leaves the
    held-out dip-angle spread worse than the raw readings do (by more than
    :data:`ecompass.fit.choice.DIP_WORSE_TOL`); returns ``(fit, choices)``."""
    if fit.spec.model == "none" or not prob.use_dip.any():
        return fit, choices
    none = choice.fit_none(prob, priors)
    if none is None:
        return fit, choices
    with_fit, raw = choice.dip_against_none(prob, fit, none, priors)
    if not (np.isfinite(with_fit) and np.isfinite(raw)):
        return fit, choices
    if with_fit <= raw * (1.0 + choice.DIP_WORSE_TOL) + choice.DIP_WORSE_FLOOR_DEG:
        log.append(f"against no calibration: held-out dip spread {raw:.3f} deg raw, {with_fit:.3f} deg with "
                   f"{fit.spec.name()}")
        return fit, choices
    why = (f"the {fit.spec.name()} calibration leaves a held-out dip-angle spread of {with_fit:.2f} deg, worse "
           f"than the raw readings' {raw:.2f} deg: it fits something other than the sensor's distortion "
           "(a disturbed site, motion, a field that changed during the recording)")
    if model != "auto":
        raise CalibrationRefused(f"the {model} calibration would make these data worse",
                                 [f"dip: {why}; use --model auto (it then keeps the raw readings) or record again "
                                  "away from steel, turning slowly"])
    log.append(f"against no calibration: {why}; not applied: the raw readings are used (model none), and "
               "the heading difference to it is added to the expected error")
    return none, [choice.Choice("fallback", "none", 0.0, fit)]


def _identity_bound(fit, table, e0: float, e30: float) -> dict | None:
    """Expected heading error (deg) of the identity calibration, or None when the model is not ``none``
    or no fit estimated an offset.

    The identity has no parameters of its own; the truth lies around the simplest fit that estimates an
    offset (``offset`` in 3-D, ``2d`` on planar data), within that fit's parameter uncertainty. So that
    uncertainty is added in quadrature to ``e0``/``e30`` (the model choice's share). Where that fit was
    not determined, the held-out comparison never weighed it against the identity, so the heading
    difference between the two (RMS over the data) is added in full as well.
    """
    if fit.spec.model != "none":
        return None
    d = float(fit.extra.get("identity_offset_difference_deg", 0.0))
    for name in ("offset", "2d"):
        if name in table:
            u0, u30, det = table[name]
            if np.isfinite(u0) and np.isfinite(u30):
                dd = 0.0 if det else d
                return {"from": name, "level_deg": float(np.sqrt(e0 ** 2 + u0 ** 2 + dd ** 2)),
                        "tilt30_deg": float(np.sqrt(e30 ** 2 + u30 ** 2 + dd ** 2)),
                        "uncertainty_level_deg": float(u0), "difference_deg": d, "determined": bool(det)}
    return None


def _choice_details(prob, fit, choices, log) -> dict:
    """Stability of the decisions and the runner-up's heading difference (added to the expected error
    where a decision is not stable, see :mod:`ecompass.fit.choice`)."""
    parts = []
    sq = 0.0
    for c in choices:
        d = choice.heading_difference_deg(prob, fit, c.runner_up) if c.runner_up is not None else 0.0
        added = float(np.sqrt(max(0.0, 1.0 - c.stability)) * d)
        sq += added * added
        parts.append({"decision": c.what, "chosen": c.chosen, "stability": c.stability,
                      "runner_up": c.runner_up_name, "heading_difference_deg": d, "added_deg": added})
    out = {"decisions": parts, "disagreement_deg": float(np.sqrt(sq)),
           "stability": min((p["stability"] for p in parts), default=1.0)}
    for p in parts:
        line = (f"choice ({p['decision']}): {p['chosen']}, the same in {100 * p['stability']:.0f} % of "
                f"{choice.RESAMPLES} block-bootstrap resamples" if p["decision"] != "fallback" else
                f"choice: none (fallback from {p['runner_up']})")
        if p["runner_up"] is not None:
            line += (f"; runner-up {p['runner_up']} differs by {p['heading_difference_deg']:.2f} deg RMS in heading "
                     f"over these data, which adds {p['added_deg']:.2f} deg to the expected error")
        log.append(line)
    return out


def _refuse(down, mag, vis, summary, reasons, planar, fit=None, tilt95=None):
    from ..quality import refusal_reasons

    out = list(reasons) + refusal_reasons(down, mag, vis, planar, fit, tilt95)
    seen = []
    for r in out:
        if r not in seen:
            seen.append(r)
    return CalibrationRefused(summary, seen)
