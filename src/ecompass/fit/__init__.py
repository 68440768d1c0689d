"""Fit a magnetometer calibration ``m_cal = M (m_raw - b)``.

Models
------
``auto``      (default) the parameters the data can determine: see :mod:`.select`.
``offset``    sphere: hard iron and field strength (4 parameters).
``diagonal``  axis-aligned ellipsoid (7).
``full``      symmetric soft iron plus offset (10).
``2d``        level turns only: a robust ellipse fit to the tilt-compensated
              horizontal field; the z offset from ``--inclination`` or
              ``--field`` when given, else from the tilts if they determine it.
``note-2d``   the application note's own 2-D method (extremes of single samples).

Alignment (``align``): a magnetometer-to-accelerometer rotation, so
``M = R S``; ``auto`` keeps it only where it lowers the held-out spread of
the dip angle (3-D models).

Estimation: a reweighted algebraic fit over all samples (streamed in
chunks) starts a robust geometric fit of the field magnitude and the dip
angle (:mod:`.geometric`) on at most :data:`MAX_FIT` samples thinned evenly
in time (enough that the parameter uncertainty is far below the noise);
the residual and rejection count are then streamed over all samples.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..apply import apply_calibration
from ..errors import UserError
from ..heading import horizontal_field
from ..quality import angle_coverage_deg
from . import select
from .ellipsoid import CHUNK
from .geometric import GeometricFit, Priors, Problem, Spec, gain, pack, refine, residual_parts, unpack
from .planar import conic_fit_2d, level_rotation, note_2d_fit, tilt_deg
from .robust import REJECT_SIGMA, robust_algebraic_fit
from .static import static_mask, unit_down
from .uncertainty import noise_heading_error, z_offset_sensitivity

MODELS = ("auto", "offset", "diagonal", "full", "2d", "note-2d")
ALIGN = ("auto", "on", "off")
MIN_SAMPLES = {"offset": 4, "diagonal": 7, "full": 10, "2d": 6, "note-2d": 3, "auto": 4}
#: Samples used by the nonlinear fits (thinned evenly in time beyond this).
MAX_FIT = 4000
#: Quasi-static tilts (95th percentile, degrees) below which data count as planar.
PLANAR_TILT_DEG = 12.0
#: Least heading coverage (degrees of azimuth of the horizontal field) for a 2-D fit.
MIN_AZIMUTH_DEG = 90.0
#: Heading error (degrees at 30 deg tilt) per standard deviation of the z offset above
#: which the tilts are said not to determine it.
Z_DETERMINED_DEG = 1.0
#: Above this expected heading error (degrees, at level) an explicitly asked-for
#: model is refused rather than written.
REFUSE_DEG = 5.0
#: Least quasi-static samples for the dip residual and the alignment.
MIN_STATIC = 30
#: chi-square (3 degrees of freedom) an alignment rotation must exceed: p = 0.001.
ROTATION_CHI2 = 16.3


class CalibrationRefused(UserError):
    """The data cannot support the calibration asked for.

    Attributes
    ----------
    reasons : list of str
        One line per reason, each naming the cause and the motion to add.
    """

    def __init__(self, summary: str, reasons: list):
        self.summary = summary
        self.reasons = list(reasons)
        super().__init__(summary + (": " + "; ".join(self.reasons) if self.reasons else ""))


@dataclass
class FitResult:
    """A fitted calibration and the numbers that describe it.

    Attributes
    ----------
    model : str
        Model used (``offset``, ``diagonal``, ``full``, ``2d``, ``note-2d``).
    offset : numpy.ndarray, shape (3,)
        Hard iron ``b``, Gauss.
    matrix : numpy.ndarray, shape (3, 3)
        ``M`` (``R S`` when aligned); det 1 unless a field strength was
        given, in which case ``|m_cal|`` is that field; the identity for
        ``offset``.
    field_strength : float
        Mean ``|m_cal|``, Gauss.
    residual_pct : float
        RMS of ``(|m_cal| - mean) / mean`` over the inliers, percent.
    residual_before_pct : float
        The same for the raw field (all samples).
    samples : int
        Samples given (finite rows).
    rejected : int
        Samples rejected as disturbed (field magnitude beyond 4.5 robust
        standard deviations).
    aligned : bool
        Whether ``M`` includes an alignment rotation.
    details : dict
        Model-specific values and the selection record.
    quality : dict
        The quality report (:func:`ecompass.quality.assess`).
    """

    model: str
    offset: np.ndarray
    matrix: np.ndarray
    field_strength: float
    residual_pct: float
    residual_before_pct: float
    samples: int
    rejected: int = 0
    aligned: bool = False
    details: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    fit: GeometricFit | None = None


def residual_pct(m: np.ndarray) -> float:
    """RMS of ``(|m| - mean|m|)`` relative to ``mean|m|``, percent (streamed in chunks)."""
    n = np.concatenate([np.linalg.norm(m[i:i + CHUNK], axis=1) for i in range(0, len(m), CHUNK)])
    return _norm_residual_pct(n)


def _norm_residual_pct(n: np.ndarray) -> float:
    mean = n.mean()
    return float(100.0 * np.sqrt(np.mean((n - mean) ** 2)) / mean)


def valid_rows(down: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Rows with finite, non-zero gravity and field."""
    ok = np.all(np.isfinite(down), axis=1) & np.all(np.isfinite(mag), axis=1)
    ok &= np.linalg.norm(mag, axis=1) > 0
    ok &= np.linalg.norm(down, axis=1) > 0
    return ok


def thin_rows(n: int, k: int = MAX_FIT) -> np.ndarray:
    """At most ``k`` row indices spread evenly over ``0..n-1`` (time order kept)."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, k).round().astype(int))


def _inflation(r: np.ndarray) -> float:
    """Variance inflation for time-correlated residuals (batch means, 30 batches).

    Neighbouring samples of a real recording share their errors, so the
    parameter covariance from independent-sample theory is too small by
    about this factor. It is 1 for independent residuals.
    """
    r = r[np.isfinite(r)]
    if r.size < 300:
        return 1.0
    nb = 30
    size = r.size // nb
    means = r[:size * nb].reshape(nb, size).mean(axis=1)
    v = np.var(r)
    if v <= 0:
        return 1.0
    return float(max(1.0, np.var(means, ddof=1) * size / v))


def _mu_start(prob: Problem, b, m) -> float:
    c = (prob.mag - b) @ m.T
    n = np.linalg.norm(c, axis=1)
    if not prob.use_dip.any():
        return 0.5
    return float(np.median(np.einsum("ij,ij->i", prob.down, c)[prob.use_dip] / n[prob.use_dip]))


def _with_align(p: np.ndarray, spec: Spec) -> tuple[Spec, np.ndarray]:
    s = Spec(spec.model, True)
    return s, np.concatenate([p[:-1], [0.0, 0.0, 0.0], p[-1:]])


def _final_matrix(m: np.ndarray, model: str, field_g: float | None):
    """Scale the normalised ``M`` (|M(m-b)| = 1) to the output convention."""
    if field_g:
        return m * field_g
    if model in ("none", "offset"):
        k = np.cbrt(abs(np.linalg.det(m)))
        return m / k          # the identity (times a rotation if aligned)
    return m / np.cbrt(abs(np.linalg.det(m)))


# ------------------------------------------------------------------- 3-D


def _fit_3d(mag_all, prob: Problem, models, align: str, priors: Priors, log: list):
    """Robust fits of the 3-D ``models``, selection, alignment.

    Returns ``(fit, table, inflation)`` where ``table`` maps names to
    ``(E_level, E_30, determined)``; ``fit`` is ``None`` when no model is
    determined.
    """
    init = None
    for m0 in ("full", "diagonal", "offset"):
        init = robust_algebraic_fit(mag_all, m0)
        if init is not None:
            break
    if init is None:
        return None, {}, 1.0
    b0, mn0 = init
    mu0 = _mu_start(prob, b0, mn0)
    starts = {name: (Spec(name), pack(b0, mn0, mu0, Spec(name))) for name in models}
    fits = {}
    prev = None
    for name in models:          # each model starts from the simpler one's solution
        spec, p0 = starts[name]
        if prev is not None and prev.spec.model != "none":
            pb, pm, pmu = unpack(prev.p, prev.spec)
            p0 = pack(pb, pm, pmu, spec)
        try:
            f = refine(prob, spec, p0, priors)
        except (ValueError, np.linalg.LinAlgError):
            continue
        fits[name] = f
        prev = f
    if not fits:
        return None, {}, 1.0
    most = fits[list(fits)[-1]]
    r1, _ = residual_parts(most.p, most.spec, prob)
    infl = _inflation(np.where(most.inlier1, r1, np.nan))
    table = {}
    for name, f in fits.items():
        # Determined or not is a question of geometry (coverage), so it is judged on the
        # covariance for independent samples; time-correlated errors are added to the
        # reported uncertainty afterwards.
        e0, e30 = select.heading_uncertainty(f)
        table[name] = (e0, e30, e30 <= select.DETERMINED_DEG)
    determined = [n for n in fits if table[n][2]]
    if len(models) == 1:
        name = models[0]
        if name not in fits:
            return None, table, infl
        chosen = fits[name]
    else:
        if not determined:
            return None, table, infl
        s1 = min(fits[n].sigma1 for n in determined)
        s2 = min(fits[n].sigma2 for n in determined)
        chosen_name = determined[0]
        chosen_ho = select.held_out(prob, fits[chosen_name], s1, s2, priors)
        for name in determined[1:]:
            ho = select.held_out(prob, fits[name], s1, s2, priors)
            ok, t, gain = select.better(chosen_ho.total, ho.total)
            log.append(f"{name} against {chosen_name}: held-out loss {100 * gain:+.1f} % "
                       f"(t = {t:.1f}): {'kept' if ok else 'not better beyond noise'}")
            if ok:
                chosen_name, chosen_ho = name, ho
        chosen = fits[chosen_name]
    # Alignment rotation.
    n_static = int(np.count_nonzero(prob.use_dip & chosen.inlier1))
    if align == "off":
        log.append("alignment: off (--align off)")
    elif n_static < MIN_STATIC:
        log.append(f"alignment: not fitted, only {n_static} quasi-static samples")
    else:
        spec_a, p_a = _with_align(chosen.p, chosen.spec)
        try:
            fa = refine(prob, spec_a, p_a, priors)
        except (ValueError, np.linalg.LinAlgError):
            fa = None
        if fa is not None:
            ang = _rotation_deg(fa)
            if align == "on":
                log.append(f"alignment: rotation of {ang:.2f} deg applied (--align on)")
                chosen = fa
            else:
                s2 = min(chosen.sigma2, fa.sigma2)
                h0 = select.held_out(prob, chosen, chosen.sigma1, s2, priors)
                h1 = select.held_out(prob, fa, chosen.sigma1, s2, priors)
                ok, t, gain = select.better(h0.loss2, h1.loss2)
                # The rotation must also stand out of its own uncertainty (time-correlated
                # errors included), or a rotation is fitting model error.
                chi2 = _rotation_chi2(fa, infl)
                det_ok = chi2 > ROTATION_CHI2
                verdict = ("applied" if ok and det_ok else "not applied: it does not reduce the held-out "
                           "dip-angle spread beyond noise" if not ok else
                           f"not applied: it is not determined beyond its uncertainty (chi2 {chi2:.1f})")
                ok = ok and det_ok
                log.append(f"alignment: rotation of {ang:.2f} deg; held-out dip spread "
                           f"{h0.dip_rms_deg:.3f} -> {h1.dip_rms_deg:.3f} deg (t = {t:.1f}); {verdict}")
                if ok:
                    chosen = fa
                chosen.extra["alignment_tested_deg"] = ang
                chosen.extra["alignment_dip_rms_deg"] = [h0.dip_rms_deg, h1.dip_rms_deg]
    if chosen.spec.name() not in table:
        e0, e30 = select.heading_uncertainty(chosen)
        table[chosen.spec.name()] = (e0, e30, e30 <= select.DETERMINED_DEG)
    return chosen, table, infl


def _rotation_chi2(fit: GeometricFit, inflation: float = 1.0) -> float:
    """``w^T C_w^-1 w`` of the fitted rotation vector ``w`` (3 degrees of freedom)."""
    j = {"none": 1, "offset": 4, "diagonal": 6, "full": 9}[fit.spec.model]
    w = fit.p[j:j + 3]
    c = fit.cov[j:j + 3, j:j + 3] * inflation
    try:
        return float(w @ np.linalg.solve(c, w))
    except np.linalg.LinAlgError:
        return 0.0


def _rotation_deg(fit: GeometricFit) -> float:
    """Angle (degrees) of the alignment rotation in an aligned fit."""
    j = {"none": 1, "offset": 4, "diagonal": 6, "full": 9}[fit.spec.model]
    return float(np.degrees(np.linalg.norm(fit.p[j:j + 3])))


# ------------------------------------------------------------------- 2-D


def _fit_2d(down, mag, qs, prob: Problem, priors: Priors, log: list, rows):
    """The improved 2-D model; returns ``(fit, info)``."""
    dq = down[qs] if np.count_nonzero(qs) >= 10 else down
    u = level_rotation(dq[::max(1, len(dq) // 20000)])
    ml = prob.mag @ u.T
    sel = prob.use_dip if np.count_nonzero(prob.use_dip) >= 10 else np.ones(len(ml), bool)
    info = {"level_rotation": u}
    fits = {}
    for soft in (False, True):
        init = conic_fit_2d(ml[sel, 0], ml[sel, 1], ellipse=soft)
        if init is None:
            continue
        ctr, s2 = init
        rh = 1.0 / np.sqrt(abs(np.linalg.det(s2)))          # horizontal radius, Gauss
        mz = float(np.median(ml[sel, 2]))
        bz0 = _z_offset_from_priors(priors, rh, mz)
        bz_held = bz0 if bz0 is not None else 0.0
        v = mz - bz_held
        fr = np.hypot(rh, v)
        b_level = np.array([ctr[0], ctr[1], bz_held])
        m_level = np.zeros((3, 3))
        m_level[:2, :2] = s2 * rh / fr
        m_level[2, 2] = 1.0 / fr
        b0, m0 = u.T @ b_level, u.T @ m_level @ u
        # First with the z offset held (always well posed), then freed.
        spec_h = Spec("2d", level=u, soft2d=soft, bz=bz_held)
        try:
            fh = refine(prob, spec_h, pack(b0, m0, v / fr, spec_h), priors)
        except (ValueError, np.linalg.LinAlgError):
            continue
        spec = Spec("2d", level=u, soft2d=soft, bz=None)
        pz = replace(priors, z_offset_g=bz_held)
        pb, pm, pmu = unpack(fh.p, spec_h)
        try:
            f = refine(prob, spec, pack(pb, pm, pmu, spec), pz)
            sd = float(np.sqrt(max(f.cov[2, 2], 0.0)))
            zerr = z_offset_sensitivity(f.p, spec, 30.0, sd)
        except (ValueError, np.linalg.LinAlgError):
            f, sd, zerr = None, float("inf"), float("inf")
        if f is None or not np.isfinite(zerr) or zerr > Z_DETERMINED_DEG:
            f = fh
            f.extra["z_offset"] = "prior" if bz0 is not None else "unobserved"
        else:
            f.extra["z_offset"] = "prior" if bz0 is not None else "tilts"
        f.extra["z_sigma_g"] = sd
        fits["ellipse" if soft else "circle"] = f
    if not fits:
        return None, info
    if len(fits) == 2:
        s1 = min(f.sigma1 for f in fits.values())
        s2 = min(f.sigma2 for f in fits.values())
        h0 = select.held_out(prob, fits["circle"], s1, s2, priors)
        h1 = select.held_out(prob, fits["ellipse"], s1, s2, priors)
        ok, t, gain = select.better(h0.total, h1.total)
        log.append(f"2d ellipse against circle: held-out loss {100 * gain:+.1f} % (t = {t:.1f}): "
                   f"{'ellipse kept' if ok else 'circle kept (the ellipse is not better beyond noise)'}")
        chosen = fits["ellipse"] if ok else fits["circle"]
    else:
        chosen = next(iter(fits.values()))
    return chosen, info


def _has_z_prior(priors: Priors) -> bool:
    return priors.inclination_deg is not None or bool(priors.field_g)


def _z_offset_from_priors(priors: Priors, rh: float, mz: float):
    """Level-frame z offset (Gauss) implied by a known inclination or field, or ``None``.

    With the inclination, the vertical field is ``H tan(I)``; with only the
    field strength ``F`` (and the raw readings in correct Gauss) it is
    ``sqrt(F^2 - H^2)``, with the sign of the raw vertical reading.
    """
    if priors.inclination_deg is not None:
        v = rh * np.tan(np.radians(priors.inclination_deg))
        return mz - v
    if priors.field_g and priors.field_g > rh:
        v = np.sqrt(priors.field_g ** 2 - rh ** 2) * (1.0 if mz >= 0 else -1.0)
        return mz - v
    return None


# ------------------------------------------------------------------- driver


def fit_calibration(down: np.ndarray, mag: np.ndarray, model: str = "auto",
                    field_strength: float | None = None, inclination_deg: float | None = None,
                    align: str = "auto", gyro: np.ndarray | None = None,
                    max_fit: int = MAX_FIT, assess: bool = True) -> FitResult:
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
        Body rates, rad/s (sharpens the quasi-static gate).
    max_fit : int
        Samples in the nonlinear fits (thinned in time beyond this).
    assess : bool
        Compute the quality report (:func:`ecompass.quality.assess`).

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
    down, mag = down[ok], mag[ok]
    gyro = None if gyro is None else np.asarray(gyro, float)[ok]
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
    rows = thin_rows(n, max_fit)
    prob = Problem(mag[rows], unit_down(down[rows]), qs[rows])
    log = []
    dq = down[qs] if np.count_nonzero(qs) >= 10 else down
    dq = dq[::max(1, len(dq) // 20000)]
    tilts = tilt_deg(dq, level_rotation(dq))
    tilt95 = float(np.percentile(tilts, 95))
    planar = tilt95 < PLANAR_TILT_DEG
    details = {"tilt95_deg": tilt95, "static_samples": int(np.count_nonzero(qs)), "fit_samples": int(len(rows))}
    fit = None
    table = {}
    infl = 1.0
    refusal = []
    if model in ("offset", "diagonal", "full") and planar:
        refusal.append(f"coverage: the tilts stay within {tilt95:.1f} deg of level (95th percentile), which "
                       f"cannot determine the 3-D {model} model; use --model 2d (or auto), or tilt the "
                       "sensor through large angles")
        raise _refuse(down, mag, qs, f"cannot fit the {model} model", refusal, planar, None, tilt95)
    if model in ("offset", "diagonal", "full") or (model == "auto" and not planar):
        models = ("none", "offset", "diagonal", "full") if model == "auto" else (model,)
        fit, table, infl = _fit_3d(mag, prob, models, align, priors, log)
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
            raise _refuse(down, mag, qs, f"cannot fit the {model} model", refusal, planar, None, tilt95)
    elif model == "2d":
        log.append("2d model (--model 2d)")
    else:
        log.append(f"tilts within {tilt95:.1f} deg of level (95th percentile): planar data, 2d model")
    if fit is None:
        if align == "on":
            log.append("alignment: not fitted for the 2d model (level turns cannot tell a rotation about "
                       "the vertical from a heading offset)")
        fit, info = _fit_2d(down, mag, qs, prob, priors, log, rows)
        if fit is None:
            raise _refuse(down, mag, qs, "cannot calibrate these data", refusal, planar, None, tilt95)
        infl = _inflation(np.where(fit.inlier1, residual_parts(fit.p, fit.spec, prob)[0], np.nan))
        e0, e30 = select.heading_uncertainty(fit)
        table["2d"] = (e0, e30, e0 <= select.DETERMINED_DEG)
        b2, m2, _ = unpack(fit.p, fit.spec)
        h = horizontal_field(prob.down[prob.use_dip] if prob.use_dip.any() else prob.down,
                             apply_calibration(prob.mag[prob.use_dip] if prob.use_dip.any() else prob.mag, b2, m2))
        az = angle_coverage_deg(np.arctan2(h[:, 1], h[:, 0]))
        if az < MIN_AZIMUTH_DEG:
            refusal.append(f"coverage: a 2-D calibration needs the heading to turn through at least "
                           f"{MIN_AZIMUTH_DEG:.0f} deg (a full circle for a good one); these data turn through "
                           f"{az:.0f} deg")
        elif e0 > select.DETERMINED_DEG:
            refusal.append(f"coverage: not even the 2d model is determined (the parameter uncertainty "
                           f"leaves {e0:.1f} deg of heading error at level)")
        if az < MIN_AZIMUTH_DEG or e0 > select.DETERMINED_DEG:
            raise _refuse(down, mag, qs, "cannot calibrate these data", refusal, planar, fit, tilt95)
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
    details.update({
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
    if assess:
        from ..quality import assess as _assess
        res.quality = _assess(down, mag, res, gyro=gyro, priors=priors, static=qs)
    return res


def _polar(m: np.ndarray):
    """``M = R S`` with ``R`` a rotation and ``S`` symmetric positive definite."""
    u, s, vt = np.linalg.svd(m)
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r, r.T @ m


def _refuse(down, mag, qs, summary, reasons, planar, fit=None, tilt95=None):
    from ..quality import refusal_reasons

    out = list(reasons) + refusal_reasons(down, mag, qs, planar, fit, tilt95)
    seen = []
    for r in out:
        if r not in seen:
            seen.append(r)
    return CalibrationRefused(summary, seen)
