"""The calibration quality report: what the data support and why a calibration is poor.

Numbers: field-magnitude residual before and after; coverage as the
percentage of 100 equal-area regions of the sphere of field directions and
as degrees of rotation about each axis; the dip angle and its spread; the
parameter uncertainty; the expected heading error at level and at 30 deg
tilt. Reasons: each names a cause and the motion or option that fixes it.
The report is a JSON-ready dict; ``report["report_lines"]`` is what the
command line prints.
"""
from __future__ import annotations

import numpy as np

from .apply import apply_calibration
from .coverage import angle_coverage_deg, coverage_pct, heading_coverage  # noqa: F401 (angle_coverage_deg: public here too)
from .heading import horizontal_field
from .rows import take_rows

#: Quasi-static tilts (95th percentile, degrees) below which data count as planar (as the fit's).
PLANAR_TILT_DEG = 12.0
#: Below this percentage of the 100 regions, coverage is called partial.
PARTIAL_COVERAGE_PCT = 40.0
#: Degrees of rotation about a horizontal axis below which it is "no rotation".
NO_ROTATION_DEG = 30.0
#: ... and below which it is "little rotation" (for a 3-D calibration).
LITTLE_ROTATION_DEG = 120.0
#: Heading coverage (degrees) below which a turn is incomplete.
FULL_TURN_DEG = 330.0
HIGH_RESIDUAL_PCT = 2.0
HIGH_DIP_SPREAD_DEG = 2.0
UNCERTAIN_DEG = 1.0
WEAK_HORIZONTAL_DIP_DEG = 75.0
#: Samples (thinned evenly) used for the coverage and dip statistics.
DIAGNOSTIC_SAMPLES = 50000
MOTION = {
    "x": "roll it left and right",
    "y": "tilt the nose up and down",
    "vertical": "turn it through a full circle about the vertical",
}


def _unit(v):
    n = np.linalg.norm(v, axis=1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def dip_angles_deg(down: np.ndarray, mag_cal: np.ndarray) -> np.ndarray:
    """Angle of the field below the horizontal, degrees, per sample."""
    s = np.einsum("ij,ij->i", _unit(down), _unit(mag_cal))
    return np.degrees(np.arcsin(np.clip(s, -1.0, 1.0)))


def _spread(a: np.ndarray) -> float:
    a = a[np.isfinite(a)]
    if a.size < 2:
        return float("nan")
    return float(np.std(a))


def rotation_coverage(down: np.ndarray, mag_cal: np.ndarray, static: np.ndarray | None = None,
                      level: np.ndarray | None = None) -> dict:
    """Degrees of rotation visited about the level x and y axes and about the vertical.

    Rotation about a horizontal axis turns gravity about it, so it is read
    from the quasi-static gravity directions in the mean level frame;
    rotation about the vertical turns the horizontal field, so it is read
    from the azimuth of the tilt-compensated calibrated field.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    mag_cal : numpy.ndarray, shape (N, 3)
        Calibrated (or best available) field, Gauss.
    static : numpy.ndarray of bool, optional
        Quasi-static rows.
    level : numpy.ndarray, shape (3, 3), optional
        Body to mean-level rotation (computed when not given).

    Returns
    -------
    dict
        ``x``, ``y``, ``vertical``: degrees (0-360); ``axis_names``: which
        body axis is nearest each level axis.
    """
    from .fit.planar import level_rotation

    used_static = not (static is None or np.count_nonzero(static) < 10)
    rows = np.flatnonzero(static) if used_static else None
    d = take_rows(down, rows) if used_static else down
    u = level_rotation(d) if level is None else level
    dl = _unit(d) @ u.T
    rx = angle_coverage_deg(np.arctan2(dl[:, 1], dl[:, 2]))
    ry = angle_coverage_deg(np.arctan2(-dl[:, 0], dl[:, 2]))
    h = horizontal_field(d, take_rows(mag_cal, rows) if used_static else mag_cal)
    rz = angle_coverage_deg(np.arctan2(h[:, 1], h[:, 0]))
    names = ["xyz"[int(np.argmax(np.abs(u[k])))] for k in range(3)]
    return {"x": rx, "y": ry, "vertical": rz, "axis_names": names, "samples": int(len(d)),
            "counted": f"{len(d)} quasi-static samples" if used_static else f"all {len(d)} samples"}


def motion_hints(rot: dict, three_d: bool = True) -> list:
    """Reasons naming the missing rotations and the motion to add."""
    out = []
    names = rot.get("axis_names", ["x", "y", "z"])
    for k, key in enumerate(("x", "y")):
        deg = rot[key]
        axis = names[k]
        if deg < NO_ROTATION_DEG:
            out.append(f"no rotation about the {axis} axis ({deg:.0f} deg): {MOTION[key]}")
        elif three_d and deg < LITTLE_ROTATION_DEG:
            out.append(f"little rotation about the {axis} axis ({deg:.0f} deg): {MOTION[key]} further")
    if rot["vertical"] < FULL_TURN_DEG:
        out.append(f"the heading turned through only {rot['vertical']:.0f} of 360 deg (azimuth of the horizontal "
                   f"field swept, {rot.get('counted', 'quasi-static samples')}): {MOTION['vertical']}")
    return out


def _parameter_sigma(res, field_g):
    """1-sigma of the output offset (Gauss) and matrix entries from the fit covariance."""
    from .fit.result import _final_matrix
    from .fit.geometric import central_difference, unpack

    f = res.fit
    if f is None:
        return None, None
    p = np.asarray(f.p, float)

    def out(q):
        b, m, _ = unpack(q, f.spec)
        return np.concatenate([b, _final_matrix(m, f.spec.model, field_g).ravel()])

    j = central_difference(out, p, 1e-7)
    infl = float(res.details.get("inflation_all", res.details.get("inflation", 1.0)))
    cov = j @ (f.cov * infl) @ j.T
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    return sd[:3], sd[3:].reshape(3, 3)


def assess(down: np.ndarray, mag: np.ndarray, res, gyro=None, priors=None, static=None,
           orientation=None) -> dict:
    """Quality report of a fitted calibration on the samples it was fitted to.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss.
    res : ecompass.fit.FitResult
    gyro : numpy.ndarray, optional
        Body rates, rad/s.
    priors : ecompass.fit.geometric.Priors, optional
    static : numpy.ndarray of bool, optional
        Quasi-static rows (computed when not given): the dip statistics.
    orientation : numpy.ndarray of bool, optional
        Rows whose accelerometer says which orientation the sensor was in (the
        coverage and planarity figures; :func:`ecompass.fit.static.orientation_mask`
        when not given).

    Returns
    -------
    dict
        Numbers, ``reasons`` (list of {code, severity, text}) and ``report_lines``.
    """
    from .fit.static import orientation_mask, static_mask

    qs = static_mask(down, gyro) if static is None else static
    vis = (orientation_mask(down) if gyro is not None else qs) if orientation is None else orientation
    # The heading coverage every command prints (one definition, on all the samples).
    cal = apply_calibration(mag, res.offset, res.matrix)
    vertical = heading_coverage(down, [mag, cal], vis)
    # Coverage and dip statistics do not need every sample of a long log.
    step = max(1, len(mag) // DIAGNOSTIC_SAMPLES)
    if step > 1:
        down, mag, qs, vis = down[::step], mag[::step], qs[::step], vis[::step]
        cal = apply_calibration(mag, res.offset, res.matrix)
    det = res.details or {}
    still = np.flatnonzero(qs)
    down_q = take_rows(down, still)
    dip_b = dip_angles_deg(down_q, take_rows(mag, still)) if still.size else np.zeros(0)
    dip_a = dip_angles_deg(down_q, take_rows(cal, still)) if still.size else np.zeros(0)
    level = det.get("level_rotation")
    rot = rotation_coverage(down, cal, vis, None if level is None else np.asarray(level))
    rot["vertical"], rot["counted"], rot["vertical_each"] = vertical
    cov_pct = coverage_pct(cal)
    sd_b, sd_m = _parameter_sigma(res, None if priors is None else priors.field_g)
    e0 = det.get("heading_error_level_deg")
    e30 = det.get("heading_error_30deg_deg")
    noise = det.get("heading_noise_deg")
    two_d = res.model in ("2d", "note-2d")
    q = {
        "model": res.model,
        "residual_before_pct": res.residual_before_pct,
        "residual_after_pct": res.residual_pct,
        "coverage_pct": cov_pct,
        "rotation_coverage_deg": {k: rot[k] for k in ("x", "y", "vertical")},
        "dip_deg": float(np.median(dip_a)) if dip_a.size else None,
        "dip_spread_before_deg": _spread(dip_b),
        "dip_spread_deg": _spread(dip_a),
        "static_samples": int(det.get("static_samples", np.count_nonzero(qs))),
        "rejected": int(res.rejected),
        "rejected_pct": 100.0 * res.rejected / max(res.samples, 1),
        "expected_heading_error_deg": {"level": e0, "tilt30": e30, "per_sample_noise": noise},
        "parameter_sigma": {"offset_g": sd_b, "matrix": sd_m},
        "aligned": bool(res.aligned),
        "selection": list(det.get("selection", [])),
        "model_choice": det.get("model_choice"),
    }
    reasons = []

    def add(code, text, severity="warning"):
        reasons.append({"code": code, "severity": severity, "text": text})

    # --- coverage
    if two_d:
        tilt95 = det.get("tilt95_deg")
        if tilt95 is None:
            from .fit.planar import level_rotation, tilt_deg

            dq = take_rows(down, vis) if np.count_nonzero(vis) >= 10 else down
            tilt95 = float(np.percentile(tilt_deg(dq, level_rotation(dq)), 95)) if len(dq) else float("nan")
        counted = f"{np.count_nonzero(vis)} quasi-static samples" if np.count_nonzero(vis) >= 10 else "all samples"
        if np.isfinite(tilt95) and tilt95 >= PLANAR_TILT_DEG:
            add("planar", f"not planar: tilts reach {tilt95:.0f} deg from level (95th percentile of {counted}), "
                          f"but the {res.model} model assumes level turns: headings off level are wrong; use "
                          "--model auto for 3-D data")
        else:
            add("planar", f"planar data: tilts within {tilt95:.0f} deg of level (95th percentile of {counted}); "
                          "the 2d model is right near level only", "info")
        if rot["vertical"] < FULL_TURN_DEG:
            raw, calibrated = rot["vertical_each"]
            both = (f"{raw:.0f} deg raw, {calibrated:.0f} deg with this calibration, whose own centre can widen "
                    "the arc; " if abs(raw - calibrated) >= 10 else "")
            add("coverage", f"coverage: incomplete azimuth coverage: the heading turned through "
                            f"{rot['vertical']:.0f} of 360 deg (azimuth of the horizontal field, {both}"
                            f"{rot.get('counted', 'quasi-static samples')}): {MOTION['vertical']}")
        zmode = det.get("z_offset")
        zs = det.get("z_heading_deg_per_0.01G_at_30deg")
        if res.model == "note-2d":
            add("z-offset", "z offset: not estimated by the note's method (held at 0); heading is wrong "
                            "by about sin(tilt) * b_z / H once the sensor tilts; use --model 2d with "
                            "--inclination or --field")
        elif zmode == "unobserved":
            add("z-offset", f"z offset: not observable from level turns (held at {det.get('z_offset_held_g', 0):+.3f} G): "
                            f"each 0.01 G of z offset error turns the heading by {zs:.1f} deg at 30 deg tilt; "
                            "give --inclination DEG or --field G for the site (World Magnetic Model), "
                            "or tilt the vehicle while turning")
        elif zmode == "tilts":
            add("z-offset", f"z offset: estimated from the tilts while turning "
                            f"(+/- {det.get('z_sigma_g', float('nan')):.4f} G)", "info")
        elif zmode == "prior":
            add("z-offset", "z offset: from the given --inclination/--field", "info")
    else:
        hints = motion_hints(rot, three_d=True)
        if cov_pct < PARTIAL_COVERAGE_PCT or hints:
            sev = "warning" if (e30 or 0) > UNCERTAIN_DEG / 2 else "info"
            add("coverage", f"coverage: {cov_pct:.0f} % of the sphere of field directions"
                            + ("" if sev == "warning" else "; partial, but the dip-angle constraint "
                               "still determines the parameters")
                            + ("; " + "; ".join(hints) if hints else ""), sev)
    # --- uncertainty
    if e30 is not None and e30 > UNCERTAIN_DEG and not two_d:
        hints = motion_hints(rot)
        cause = ("add motion: " + "; ".join(hints)) if hints else (
            "the coverage is good, so it is the scatter left in the field (see the residual and dip "
            "spread) that limits it")
        add("uncertain", f"uncertain: the {_what_limits(det)} leaves {e30:.1f} deg of heading error "
                         f"at 30 deg tilt; {cause}")
    if e0 is not None and e0 > UNCERTAIN_DEG and two_d:
        add("uncertain", f"uncertain: the {_what_limits(det)} leaves {e0:.1f} deg of heading error at level; "
                         f"{MOTION['vertical']}")
    if res.samples < 300:
        add("few-samples", f"few samples: {res.samples}; the expected heading error above accounts for it",
            "info")
    # --- disturbances
    if q["rejected_pct"] > 1.0:
        sev = "warning" if q["rejected_pct"] > 10 else "info"
        add("disturbed", f"disturbances: {res.rejected} sample{'' if res.rejected == 1 else 's'} "
                         f"({q['rejected_pct']:.1f} %) rejected: their "
                         "field magnitude is off by more than 4.5 standard deviations (a magnet, motor "
                         "current or steel nearby)", sev)
    if res.residual_pct > HIGH_RESIDUAL_PCT:
        add("residual", f"residual: the field magnitude still varies by {res.residual_pct:.1f} % after "
                        "calibration: a disturbance that moves with the sensor or changes in time; "
                        "calibrate away from iron and motors")
    if np.isfinite(q["dip_spread_deg"]) and q["dip_spread_deg"] > HIGH_DIP_SPREAD_DEG:
        add("dip-spread", f"dip angle varies by {q['dip_spread_deg']:.1f} deg (standard deviation): the "
                          "accelerometer does not measure gravity alone (move more slowly, pause in each "
                          "orientation) or the distortion changes during the recording")
    # --- alignment
    if "alignment_tested_deg" in det or res.aligned:
        ang = det.get("alignment_deg", det.get("alignment_tested_deg"))
        if res.aligned:
            add("alignment", f"alignment: magnetometer-to-accelerometer rotation of {ang:.2f} deg estimated "
                             "and applied (it reduces the dip-angle spread)", "info")
        else:
            add("alignment", f"alignment: a rotation of {ang:.2f} deg was tested and left out: it does not "
                             "reduce the held-out dip-angle spread beyond noise", "info")
    # --- field
    dip = q["dip_deg"]
    if dip is not None and abs(dip) > WEAK_HORIZONTAL_DIP_DEG:
        add("weak-horizontal", f"weak horizontal field: dip {dip:.0f} deg, so heading noise is "
                               f"{1 / np.cos(np.radians(dip)):.1f} times that of a horizontal field", "info")
    if priors is not None and priors.inclination_deg is not None and dip is not None and not two_d:
        if abs(dip - priors.inclination_deg) > 2.0:
            add("inclination", f"the fitted dip {dip:.1f} deg differs from --inclination "
                               f"{priors.inclination_deg:.1f} deg: a local disturbance, a wrong location or "
                               "a wrong accelerometer sign")
    q["reasons"] = reasons
    q["report_lines"] = report_lines(q, res)
    return q


def _what_limits(details: dict) -> str:
    """What the expected heading error is made of, in words."""
    mc = details.get("model_choice") or {}
    return ("parameter uncertainty with the model choice" if mc.get("disagreement_deg")
            else "parameter uncertainty alone")


def add_reason(q: dict, code: str, text: str, severity: str = "warning") -> None:
    """Add a reason to a quality report (call :func:`report_lines` again to print it)."""
    q.setdefault("reasons", []).insert(0, {"code": code, "severity": severity, "text": text})


def _fmt(v, f="{:.2f}"):
    return "n/a" if v is None or not np.isfinite(v) else f.format(v)


def report_lines(q: dict, res) -> list:
    """The printed part of the quality report."""
    lines = []
    rc = q["rotation_coverage_deg"]
    lines.append(f"coverage: {q['coverage_pct']:.0f} % of 100 equal-area regions of field directions; "
                 f"rotation seen about x {rc['x']:.0f} deg, y {rc['y']:.0f} deg, vertical {rc['vertical']:.0f} deg")
    if q.get("motion_needed") is not None:
        from .motion_needed import report_lines as motion_lines

        lines += motion_lines(q["motion_needed"], three_d=q.get("model") not in ("2d", "note-2d"))
    lines.append(f"dip angle: {_fmt(q['dip_deg'], '{:.2f}')} deg, spread (std) {_fmt(q['dip_spread_deg'], '{:.2f}')} "
                 f"deg after calibration ({_fmt(q['dip_spread_before_deg'], '{:.2f}')} deg before) on "
                 f"{q['static_samples']} quasi-static samples")
    sb = q["parameter_sigma"]["offset_g"]
    sm = q["parameter_sigma"]["matrix"]
    if sb is not None and q.get("model") != "none":
        lines.append("parameter uncertainty (1 sigma): offset +/- [" + ", ".join(f"{x:.5f}" for x in sb)
                     + f"] G; matrix entries up to +/- {float(np.max(sm)):.5f}")
    e = q["expected_heading_error_deg"]
    mc = q.get("model_choice") or {}
    lines.append(f"expected heading error from the calibration: {_fmt(e['level'])} deg level, "
                 f"{_fmt(e['tilt30'])} deg at 30 deg tilt (parameter uncertainty"
                 + (" and model choice" if mc.get("disagreement_deg") else "") + "); the field scatter left "
                 f"per sample is worth about {_fmt(e['per_sample_noise'], '{:.1f}')} deg more")
    if mc.get("decisions"):
        lines.append("model choice: " + "; ".join(choice_text(p) for p in mc["decisions"]))
    lines.append(f"rejected: {q['rejected']} sample{'' if q['rejected'] == 1 else 's'} "
                 f"({q['rejected_pct']:.1f} %) as disturbed")
    for s in q.get("segment_lines", []):
        lines.append("segments: " + s)
    for s in q["selection"]:
        lines.append("selection: " + s)
    for r in q["reasons"]:
        lines.append(("warning: " if r["severity"] == "warning" else "info: ") + r["text"])
    return lines


def choice_text(p: dict) -> str:
    """One decision of ``quality['model_choice']`` in words (how stable, what the runner-up changes)."""
    from .fit.choice import RESAMPLES

    if p["decision"] == "fallback":
        head = (f"none: the {p['runner_up']} calibration was not applied, as it leaves the held-out dip "
                "spread worse than the raw readings")
    else:
        head = (f"{p['decision']} {p['chosen']}, chosen in {100 * p['stability']:.0f} % of {RESAMPLES} "
                "block-bootstrap resamples")
    if p.get("runner_up") and p["stability"] < 1.0:
        head += (f" (runner-up {p['runner_up']}: heading differs by {p['heading_difference_deg']:.2f} deg RMS, "
                 f"adds {p['added_deg']:.2f} deg to the expected error)")
    return head


def refusal_reasons(down: np.ndarray, mag: np.ndarray, static: np.ndarray, planar: bool, fit=None,
                    tilt95_deg: float | None = None) -> list:
    """Reasons why no calibration could be fitted, with the motions to add.

    Coverage is measured on the best calibration available (the failed fit,
    or the raw field when there is none).
    """
    fields = [mag]
    if fit is not None:
        from .fit.geometric import unpack

        b, m, _ = unpack(fit.p, fit.spec)
        fields.append(apply_calibration(mag, b, m))
    # The raw heading coverage is a lower bound when a hard-iron offset exceeds the horizontal
    # field: the larger of raw and fitted, as every command prints it.
    vertical = heading_coverage(down, fields, static)
    step = max(1, len(mag) // DIAGNOSTIC_SAMPLES)
    down, static, cal = down[::step], static[::step], fields[-1][::step]
    rot = rotation_coverage(down, cal, static)
    rot["vertical"], rot["counted"] = vertical[:2]
    out = []
    if planar:
        n_static = int(np.count_nonzero(static))
        counted = f"{n_static} quasi-static samples" if n_static >= 10 else "all samples"
        within = "" if tilt95_deg is None else f" (within {tilt95_deg:.1f} deg, 95th percentile of {counted})"
        out.append(f"coverage: the tilts stay near level{within}, so no 3-D calibration is determined, and "
                   "a 2-D calibration needs turns about the vertical")
    else:
        out.append(f"coverage: {coverage_pct(cal):.0f} % of the sphere of field directions; "
                   "too little rotation for a calibration")
    out += motion_hints(rot, three_d=not planar)
    return out
