"""The 3-D models (``offset``, ``diagonal``, ``full``): robust fits, the
held-out selection among them, and the alignment rotation."""
from __future__ import annotations

import numpy as np

from . import choice, select
from .geometric import GeometricFit, Priors, Problem, Spec, pack, refine, residual_parts, unpack
from .residual import _inflation
from .robust import median, robust_algebraic_fit

#: Least quasi-static samples for the dip residual and the alignment.
MIN_STATIC = 30
#: Tilt (95th percentile of the quasi-static samples, degrees) below which the
#: alignment is not fitted (the planarity threshold of the fit's engine).
STATIC_TILT_ALIGN_DEG = 12.0
#: chi-square (3 degrees of freedom) an alignment rotation must exceed: p = 0.001.
ROTATION_CHI2 = 16.3


def _mu_start(prob: Problem, b, m) -> float:
    c = (prob.mag - b) @ m.T
    n = np.linalg.norm(c, axis=1)
    if not prob.use_dip.any():
        return 0.5
    return float(median(np.einsum("ij,ij->i", prob.down, c)[prob.use_dip] / n[prob.use_dip]))


def _with_align(p: np.ndarray, spec: Spec) -> tuple[Spec, np.ndarray]:
    s = Spec(spec.model, True)
    return s, np.concatenate([p[:-1], [0.0, 0.0, 0.0], p[-1:]])


def _fit_3d(mag_all, prob: Problem, models, align: str, priors: Priors, log: list, choices: list | None = None,
            static_tilt95_deg: float | None = None, algebraic=None, gyro_score=None,
            gyro_record: dict | None = None):
    """Robust fits of the 3-D ``models``, selection, alignment.

    ``static_tilt95_deg`` (degrees; given where a gyro gates the quasi-static
    samples) is how far those samples tilt: below
    :data:`STATIC_TILT_ALIGN_DEG` the alignment is not fitted. ``gyro_score``
    (a :class:`ecompass.calibration_gyro_ranking.GyroScorer`) ranks the
    determined models by the gyro check; what it measured goes into ``gyro_record``.

    The geometric fits start from the algebraic fit of ``mag_all``
    (:func:`ecompass.fit.robust.robust_algebraic_fit`), or from
    ``algebraic(model)`` when given (the same stage streamed over a file:
    :class:`ecompass.fit.robust.AlgebraicStream`).

    Returns ``(fit, table, inflation)`` where ``table`` maps names to
    ``(E_level, E_30, determined)``; ``fit`` is ``None`` when no model is
    determined. Each decision is appended to ``choices``
    (:class:`ecompass.fit.choice.Choice`).
    """
    init = None
    for m0 in ("full", "diagonal", "offset"):
        init = robust_algebraic_fit(mag_all, m0) if algebraic is None else algebraic(m0)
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
        losses = {n: select.held_out(prob, fits[n], s1, s2, priors).total for n in determined}
        chosen_name, stability, runner = choice.chain(losses, log)
        fit_choice = chosen_name
        if gyro_score is not None and len(determined) > 1:
            from ..calibration_gyro_ranking import rank

            scores = {}
            for n in determined:
                b, mn, _ = unpack(fits[n].p, fits[n].spec)
                scores[n] = gyro_score(b, mn)
            chosen_name, g_stab, record, line = rank(scores, fit_choice)
            log.append(line)
            if gyro_record is not None:
                gyro_record.update(record, line=line)
            if chosen_name != fit_choice:
                stability, runner = g_stab, fit_choice
        chosen = fits[chosen_name]
        if choices is not None and len(determined) > 1:
            what = "model" if chosen_name == fit_choice else "model (gyro)"
            choices.append(choice.Choice(what, chosen_name, stability, fits.get(runner)))
    # Alignment rotation.
    n_static = int(np.count_nonzero(prob.use_dip & chosen.inlier1))
    if align == "off":
        log.append("alignment: off (--align off)")
    elif n_static < MIN_STATIC:
        log.append(f"alignment: not fitted, only {n_static} quasi-static samples")
    elif static_tilt95_deg is not None and static_tilt95_deg < STATIC_TILT_ALIGN_DEG:
        # At one tilt a rotation about the vertical leaves every dip angle as it is.
        log.append(f"alignment: not fitted, the {n_static} quasi-static samples (the gyro's still ones) stay "
                   f"within {static_tilt95_deg:.1f} deg of level (95th percentile), which cannot determine a "
                   "rotation; pause at several tilts to fit one, or give --align off")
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
                _, t, gain = select.better(h0.loss2, h1.loss2)
                ok, share = choice.pair(h0.loss2, h1.loss2)
                # The rotation must also stand out of its own uncertainty (time-correlated
                # errors included), or a rotation is fitting model error.
                chi2 = _rotation_chi2(fa, infl)
                det_ok = chi2 > ROTATION_CHI2
                verdict = ("applied" if ok and det_ok else "not applied: it does not reduce the held-out "
                           f"dip-angle spread beyond noise (needs {100 * choice.KEEP_SHARE:.0f} %)" if not ok else
                           f"not applied: it is not determined beyond its uncertainty (chi2 {chi2:.1f})")
                ok = ok and det_ok
                log.append(f"alignment: rotation of {ang:.2f} deg; held-out dip spread "
                           f"{h0.dip_rms_deg:.3f} -> {h1.dip_rms_deg:.3f} deg (t = {t:.1f}), lower in "
                           f"{100 * share:.0f} % of {choice.RESAMPLES} block-bootstrap resamples; {verdict}")
                if choices is not None:
                    choices.append(choice.Choice("alignment", (fa if ok else chosen).spec.name(),
                                                 share if ok else 1.0 - share * det_ok, chosen if ok else fa))
                if ok:
                    chosen = fa
                chosen.extra["alignment_tested_deg"] = ang
                chosen.extra["alignment_dip_rms_deg"] = [h0.dip_rms_deg, h1.dip_rms_deg]
    if chosen.spec.model == "none" and "offset" in fits:
        # What the identity leaves out if the offset fit is right (see fit.engine._identity_bound).
        chosen.extra["identity_offset_difference_deg"] = choice.heading_difference_deg(prob, chosen, fits["offset"])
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
