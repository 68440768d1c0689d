"""The whole path in library form: read, normalise, fit, apply, heading.

The CLI calls these; they hold the only copy of the flow so scripts and the
command line give the same numbers.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import io
from .apply import apply_calibration
from .calfile import Calibration
from .conventions import TO_GAUSS, MagUnits
from .errors import UserError
from .fit import CalibrationRefused, fit_calibration, valid_rows
from .heading import attitude_deg
from .normalise import Normalised, normalise

CONVENTION_KEYS = ("accel_convention", "mag_units", "accel_units", "accel_axes", "mag_axes", "frame",
                   "mag_scale", "accel_scale", "forward")
READER_KEYS = ("instance", "imu_topic", "mag_topic", "raw_mag", "rate", "variables", "time_units")


def split_options(options: dict):
    """Separate convention options from reader options (``None`` = not given)."""
    conv = {k: options.get(k) for k in CONVENTION_KEYS if options.get(k) is not None}
    rd = {k: options.get(k) for k in READER_KEYS if options.get(k) is not None}
    return conv, rd


def load_normalised(path: str, inclination_deg: float | None = None, **options) -> tuple[Normalised, object]:
    """Read ``path`` and normalise it; returns ``(normalised, recording)``.

    Used where no calibration is applied: a file whose own magnetometer axes are not the
    accelerometer's is refused (:func:`ecompass.consistency.check_own_axes`).
    """
    from .consistency import check_own_axes

    conv, rd = split_options(options)
    rec = io.read(path, **rd)
    norm = normalise(rec, inclination_deg=inclination_deg, **conv)
    check_own_axes(rec, norm, conv)
    norm.warnings += units_check(norm, path, calibrated=False)
    # The reader's warnings (a log cut short ...) come first among the notes the commands print.
    norm.messages[:0] = [f"{path}: {w}" for w in rec.info.get("warnings", [])]
    return norm, rec


def units_check(norm: Normalised, path: str, calibrated: bool) -> list:
    """The heading's units check (:func:`ecompass.physical.recorded_units_check`) on a normalised recording."""
    from .physical import recorded_units_check

    c = norm.conventions
    return recorded_units_check(norm.down, norm.mag, c.accel_units, c.accel_scale, c.mag_units, path, calibrated,
                                norm.down_sizes, norm.mag_sizes)


def load_for_calibration(path: str, inclination_deg: float | None = None, **options):
    """Read ``path`` to calibrate it, deciding the axis maps and sign as ``ecompass inspect`` does.

    Without ``mag_axes`` (given or from the format), the magnetometer map, the
    accelerometer sign (unless given or the format's) and a handedness fix of
    the accelerometer map (from the gyro) come from
    :func:`ecompass.inspect.inspect_recording`; each decision is a message
    naming the option that overrides it.

    Parameters
    ----------
    path : str
        Data file.
    inclination_deg : float, optional
        Expected inclination, degrees, positive down.
    **options
        Convention and reader options the user gave (``None`` = not given).

    Returns
    -------
    norm : Normalised
    rec : Recording
    """
    conv, rd = split_options(options)
    rec = io.read(path, **rd)
    norm = normalise_for_calibration(rec, inclination_deg, conv, rd)
    # The reader's warnings come first among the notes, as for a file read in chunks.
    norm.messages[:0] = [f"{path}: {w}" for w in rec.info.get("warnings", [])]
    return norm, rec


def normalise_for_calibration(rec, inclination_deg: float | None, conv: dict, rd: dict) -> Normalised:
    """The conventions and normalisation of :func:`load_for_calibration` for a recording already read.

    Parameters
    ----------
    rec : Recording
    inclination_deg : float, optional
        Expected inclination, degrees, positive down.
    conv, rd : dict
        Convention and reader options the user gave (:func:`split_options`).
    """
    from .inspect import inspect_recording

    conv = dict(conv)
    notes, detected = [], {}
    if conv.get("mag_axes") in (None, "auto") and "mag_axes" not in rec.conventions:
        try:
            ins = inspect_recording(rec, inclination_deg=inclination_deg, reader_options=rd,
                                    **{k: v for k, v in conv.items() if k not in ("mag_axes", "forward")})
        except UserError:
            ins = None          # too few rows to inspect: normalise says what is wrong
        if ins is not None:
            conv["mag_axes"] = ins.mag_axes
            detected["mag_axes"] = "as ecompass inspect: " + ins.mag_axes_reason
            notes.append(f"mag-axes: detected {ins.mag_axes} as ecompass inspect does ({ins.mag_axes_reason}); "
                         "override with --mag-axes")
            if conv.get("accel_axes") in (None, "auto") and ins.accel_axes != (rec.conventions.get("accel_axes")
                                                                             or "x,y,z"):
                conv["accel_axes"] = ins.accel_axes
                detected["accel_axes"] = "gyro handedness"
                notes.append(f"accel-axes: {ins.accel_axes}, from the gyro ({ins.handedness.get('reason')}); "
                             "override with --accel-axes")
            if conv.get("accel_convention") is None and "accel_convention" not in rec.conventions:
                conv["accel_convention"] = ins.accel_convention
                detected["accel_convention"] = "as ecompass inspect: " + ins.accel_convention_reason.removeprefix(
                    "detected: ")
                notes.append(f"accel-convention: detected {ins.accel_convention} as ecompass inspect does "
                             f"({ins.accel_convention_reason}, with the axes above); override with "
                             "--accel-convention gravity|specific-force")
    norm = normalise(rec, inclination_deg=inclination_deg, **conv)
    norm.messages[:0] = notes
    norm.conventions.detected.update(detected)
    if "accel_convention" in detected:
        from .physical import hemisphere_warning

        south = hemisphere_warning(norm.conventions.accel_convention, inclination_deg)
        norm.warnings += [south] if south else []
    return norm


def load_for_heading(path: str, cal: Calibration, cal_path: str = "the calibration",
                     inclination_deg: float | None = None, **options):
    """Read ``path`` to apply ``cal`` to it, with conventions that agree (see :mod:`ecompass.consistency`).

    Parameters
    ----------
    path : str
        Data file.
    cal : Calibration
        The calibration to apply.
    cal_path : str
        Its file name, for messages.
    inclination_deg : float, optional
        Expected inclination, degrees, positive down.
    **options
        Convention and reader options the user gave (``None`` = not given).

    Returns
    -------
    norm : Normalised
    rec : Recording
    cal : Calibration
        ``cal`` in the axes ``norm`` is in (transformed exactly where the maps differ).
    notes : list of str
        Where the file's conventions and the calibration's differ, and what was done.
    """
    from . import consistency

    conv, rd = split_options(options)
    rec = io.read(path, **rd)
    opts, notes = consistency.heading_conventions(rec, cal, conv, cal_path)
    norm = normalise(rec, inclination_deg=inclination_deg, **opts)
    units_check(norm, path, calibrated=True)
    norm.messages[:0] = [f"{path}: {w}" for w in rec.info.get("warnings", [])]
    cal, note = consistency.calibration_in_axes(cal, norm.conventions.accel_axes, norm.conventions.mag_axes,
                                                cal_path, norm.conventions.forward)
    return norm, rec, cal, notes + ([note] if note else [])


def unreported_warnings(warnings: list, quality: dict) -> list:
    """The normalisation's ``warnings`` that the calibration's quality report does not already give."""
    said = {str(r.get("text")) for r in (quality or {}).get("reasons") or [] if isinstance(r, dict)}
    return [w for w in warnings if w not in said]


def check_calibration(norm: Normalised, cal: Calibration, source: str, cal_path: str = "the calibration",
                      inclination_deg: float | None = None) -> list:
    """Apply ``cal`` to ``norm`` and check that it fits (field strength, dip).

    ``inclination_deg`` (degrees, positive down) is the site's, from ``--location`` or
    ``--inclination``, when given: the field must dip the same way.

    Returns the warnings; raises :class:`ecompass.errors.UserError` where the
    two cannot be the same sensor's (see :func:`ecompass.consistency.check_applied`).
    """
    from .consistency import check_applied

    from .segment_calibration import calibrated_field

    # Each distortion segment with its own calibration (where the file carries them for this recording).
    mag, usable, _ = calibrated_field(norm, cal)
    return check_applied(norm.down[usable], mag[usable], cal, norm.conventions.mag_units, source, cal_path,
                         mag_raw=norm.mag[usable], inclination_deg=inclination_deg)


@dataclass
class CalibrationRun:
    """A calibration with the numbers and notes of the run that made it.

    Attributes
    ----------
    calibration : Calibration
    residual_before_pct : float
    messages : list of str
        Convention notes (detected units, signs, frame).
    normalised : Normalised
    segments : list of ecompass.segments.Segment
        Distortion segments found in the log (one when there is no step).
    rows : numpy.ndarray
        Indices (into the normalised arrays) of the samples calibrated on.
    fit : ecompass.fit.FitResult
    """

    calibration: Calibration
    residual_before_pct: float
    messages: list = field(default_factory=list)
    normalised: Normalised | None = None
    segments: list = field(default_factory=list)
    rows: np.ndarray | None = None
    fit: object = None


def calibrate(norm: Normalised, model: str = "auto", field_strength: float | None = None,
              messages: list | None = None, inclination_deg: float | None = None,
              align: str = "auto", segment="auto", reference_field_g: float | None = None,
              algebraic=None, file_parts: bool = True) -> CalibrationRun:
    """Fit a calibration to normalised data and wrap it with its conventions.

    Step changes of the distortion are looked for first
    (:func:`ecompass.segments.detect_segments`); when there are several
    segments, the fit uses the one asked for (``segment``, 1-based) or the
    longest, together with the segments of the same distortion state.

    Parameters
    ----------
    norm : Normalised
    model : {"auto", "offset", "diagonal", "full", "2d", "note-2d"}
    field_strength : float, optional
        Known field strength, Gauss.
    messages : list of str, optional
        Notes to carry (default: the normalisation's).
    inclination_deg : float, optional
        Known inclination, degrees, positive down.
    align : {"auto", "on", "off"}
    segment : int or "auto"
    reference_field_g : float, optional
        The World Magnetic Model's field at the site, Gauss: the fitted field's ratio to it is
        recorded and warned past :data:`ecompass.physical.WMM_RATIO_WARN`.
    algebraic : callable, optional
        The algebraic start streamed over every sample of the file when ``norm`` is a thinned set of it
        (:mod:`ecompass.calibrate_stream`); used only when no step change splits the log (it holds all
        the segments' samples together).
    file_parts : bool
        Also work out what only the calibration file and its report show: the motions still needed
        (``quality.motion_needed``, :mod:`ecompass.motion_needed`) and, after a step change, the calibrations
        of the other distortion states (``segments``, :mod:`ecompass.segment_calibration`). The calibration
        itself (offset, matrix, model, quality) is the same without them; ``ecompass fleet`` uses neither.

    Raises
    ------
    ecompass.fit.CalibrationRefused
        When the data cannot support a calibration (the reasons say why).
    """
    from .quality import add_reason, report_lines
    from .segments import choose, detect_segments

    from .physical import EARTH_FIELD_G, units_that_fit

    if field_strength is not None and not (np.isfinite(field_strength)
                                           and EARTH_FIELD_G[0] <= field_strength <= EARTH_FIELD_G[1]):
        fits = units_that_fit(field_strength, "gauss") if np.isfinite(field_strength) else []
        raise UserError(f"--field {field_strength:g}: give the field strength in Gauss; the Earth's is "
                        f"{EARTH_FIELD_G[0]}-{EARTH_FIELD_G[1]} G"
                        + (f" ({field_strength:g} reads as {fits[0]}: --field "
                           f"{field_strength * TO_GAUSS[MagUnits(fits[0])]:.4g})" if fits else ""))
    if inclination_deg is not None and not (np.isfinite(inclination_deg) and abs(inclination_deg) <= 90):
        raise UserError(f"--inclination {inclination_deg}: give degrees in -90..90, positive down")

    ok = valid_rows(norm.down, norm.mag)
    idx = np.flatnonzero(ok)
    try:
        segs = detect_segments(norm.mag[idx], norm.t[idx])
        chosen, k = choose(segs, segment)
        rows = idx[np.concatenate([np.arange(sg.start, sg.stop) for sg in chosen])]
        gyro = None if norm.gyro is None else norm.gyro[rows]
        score, no_score = None, ""
        if gyro is not None and model in ("auto", "offset", "diagonal", "full"):
            from .calibration_gyro_ranking import gyro_scorer

            # The gyro orientation runs over the whole recording (the chosen segments need not be adjacent).
            score, no_score = gyro_scorer(norm.t[idx], norm.down[idx], norm.mag[idx], norm.gyro[idx],
                                          np.isin(idx, rows))
        res = fit_calibration(norm.down[rows], norm.mag[rows], model=model, field_strength=field_strength,
                              inclination_deg=inclination_deg, align=align, gyro=gyro,
                              algebraic=algebraic if len(segs) == 1 else None, gyro_score=score)
    except np.linalg.LinAlgError as e:
        # Degenerate samples (all alike, or collinear) leave the fit's linear algebra without a solution.
        raise CalibrationRefused("the samples are numerically degenerate",
                                 [f"the fit's linear algebra failed ({e}): the samples are too alike or "
                                  "too few to determine a calibration; record the motion again, turning "
                                  "the sensor through a full circle and tilting it"]) from None
    q = res.quality
    q["segments"] = [{"segment": i + 1, "t_start": sg.t_start, "t_end": sg.t_end, "samples": sg.samples,
                      "state": "ABCDEFGH"[sg.state],
                      "sphere_centre_g": None if sg.offset is None else [float(x) for x in sg.offset]}
                     for i, sg in enumerate(segs)]
    q["segment_used"] = k
    if len(segs) > 1:
        same = [i + 1 for i, sg in enumerate(segs) if sg in chosen and i + 1 != k]
        with_same = f" together with segment{'s' if len(same) > 1 else ''} {', '.join(map(str, same))} " \
                    "(same distortion)" if same else ""
        add_reason(q, "step-change",
                   f"step change: the distortion changes within the log ({len(segs)} segments, "
                   f"{len({sg.state for sg in segs})} distortion states); a calibration over the whole log "
                   f"would mix them. Calibrated on segment {k}{with_same}; choose another with --segment N")
        q.setdefault("segment_lines", [sg.describe(i + 1) for i, sg in enumerate(segs)])
    try:
        _physical_checks(norm, rows, res, q, inclination_deg, reference_field_g, field_strength)
    except CalibrationRefused:
        if inclination_deg is not None and res.model not in ("2d", "note-2d"):
            _inclination_disagrees(norm, rows, res, inclination_deg, model, field_strength, align)
        raise
    if inclination_deg is not None and res.model not in ("2d", "note-2d"):
        _prior_dip_disagrees(norm, q.get("dip_deg"), inclination_deg, reference_field_g is not None,
                             int(q.get("static_samples") or len(rows)))
    if file_parts:
        from .motion_needed import motions_for_field

        # On every row fitted (the coverage figure counts the same rows), at the fitted dip.
        q["motion_needed"] = [m.to_dict() for m in motions_for_field(
            apply_calibration(norm.mag[rows], res.offset, res.matrix), q.get("dip_deg"),
            norm.conventions.frame or "z-down")]
    q["report_lines"] = report_lines(q, res)
    if "field_ratio_wmm" in q:
        q["report_lines"].append(f"field: the data measure {q['field_measured_g']:.4f} G, "
                                 f"{q['field_ratio_wmm']:.3f} times the World Magnetic Model's "
                                 f"{reference_field_g:.4f} G (M scales it to the model's)")
    if "handedness" in q:
        q["report_lines"].append("handedness (gyro): " + q["handedness"]["reason"])
    if getattr(res, "fit", None) is not None:
        from .fit.uncertainty import stored_fit

        # The heading error against tilt can then be drawn from the file alone (ecompass report).
        res.details["fit_parameters"] = stored_fit(res.fit)
    gyro_rank = (res.details or {}).get("gyro_model_check")
    if gyro_rank:
        q["gyro_model_check"] = {k: v for k, v in gyro_rank.items() if k != "line"}
        q["report_lines"].append(gyro_rank["line"])
    elif no_score:
        q["report_lines"].append(f"model (gyro): not ranked by the gyro: {no_score}"
                                 + (f"; --model {model} was judged against no calibration by the held-out "
                                    "dip spread" if model != "auto" else ""))
    if gyro is not None and model in ("offset", "diagonal", "full"):
        # Which witness judged the asked-for model against no calibration (without a gyro: always the dip test).
        q["against_none"] = {"model": model, "witness": "gyro" if gyro_rank else "dip"}
    cal = Calibration(offset=res.offset, matrix=res.matrix, model=res.model,
                      conventions=norm.conventions, field_strength=res.field_strength,
                      residual_pct=res.residual_pct, samples=res.samples,
                      quality=dict(q, residual_before_pct=res.residual_before_pct, rejected=res.rejected),
                      extra=res.details)
    usable_or_refused(cal)
    from .segment_calibration import describe, fit_segments

    cal.segments = fit_segments(norm, idx, segs, chosen, res, model) if file_parts else None
    if cal.segments:
        cal.quality["report_lines"] = list(q["report_lines"]) + ["segment calibrations (applied by heading to their own time "
                                                       "spans): " + line for line in describe(cal.segments)]
    return CalibrationRun(cal, res.residual_before_pct, list(messages or norm.messages), norm, segs, rows, res)


def usable_or_refused(cal: Calibration) -> None:
    """Refuse a fitted calibration that the calibration loader would refuse (never write one).

    Raises
    ------
    ecompass.fit.CalibrationRefused
        With the loader's reason (for example a near-singular matrix).
    """
    from . import calfile

    try:
        calfile.from_dict(calfile.json.loads(calfile.dumps(cal)), "the fitted calibration")
    except UserError as e:
        reason = str(e).replace("; re-run ecompass calibrate", "")
        raise CalibrationRefused("the fit does not give a usable calibration",
                                 [reason + "; the samples do not determine this model: record more "
                                  "varied motion, or choose a simpler --model"]) from None


def _prior_dip_disagrees(norm: Normalised, dip, inclination_deg: float, from_site: bool, samples: int) -> None:
    """Refuse a fit whose dip is far (:data:`ecompass.physical.SITE_DIP_TOLERANCE_DEG`) from the site's
    inclination (``--location``, as heading refuses it), or from an ``--inclination`` whose sign chose the
    accelerometer's: BROAD 01 with --inclination -20 or --location 0,-30 was fitted with the sign flipped,
    dip -69 deg, and written with exit 0; every heading with it was mirrored (142 deg RMS off)."""
    from .fit import CalibrationRefused
    from .physical import SITE_DIP_TOLERANCE_DEG, site_dip_reason

    if dip is None or not np.isfinite(dip) or abs(dip - inclination_deg) <= SITE_DIP_TOLERANCE_DEG:
        return
    if from_site:
        raise CalibrationRefused("the site given disagrees with the data (nothing is fitted away)",
                                 [site_dip_reason(dip, inclination_deg, samples)])
    if "accel_convention" in norm.conventions.detected:
        raise CalibrationRefused(
            "the inclination given disagrees with the data (nothing is fitted away)",
            [f"--inclination {inclination_deg:+.1f} deg, but the field dips {dip:+.1f} deg with the accelerometer "
             f"sign ({norm.conventions.accel_convention}) detected to fit the sign of --inclination: "
             f"{abs(dip - inclination_deg):.0f} deg apart, where steel or a building moves it by a few; if the "
             "sign is wrong every heading is mirrored: check --inclination, or give --accel-convention"])


def _inclination_disagrees(norm: Normalised, rows: np.ndarray, res, inclination_deg: float, model: str,
                           field_strength: float | None, align: str) -> None:
    """On a refusal with an inclination prior: when the fit without it is sound and dips elsewhere, the
    prior and the data disagree, and that, not an axis map, is the reason (raised as the refusal)."""
    from .fit import CalibrationRefused
    from .physical import convention_reasons

    try:
        free = fit_calibration(norm.down[rows], norm.mag[rows], model=model, field_strength=field_strength,
                               inclination_deg=None, align=align)
    except (CalibrationRefused, np.linalg.LinAlgError):
        return
    dip = (free.quality or {}).get("dip_deg")
    if dip is None or convention_reasons(free.quality, free.details or {}, None) or \
            abs(dip - inclination_deg) <= 2.0:
        return
    ang = (res.details or {}).get("alignment_deg", (res.details or {}).get("alignment_tested_deg"))
    raise CalibrationRefused(
        "the inclination given disagrees with the data (nothing is fitted away)",
        [f"inclination: {inclination_deg:+.1f} deg was given (--inclination, or the World Magnetic Model's at "
         f"--location), but fitted without it the field dips {dip:+.1f} deg and the conventions check out"
         + (f"; held to it, the fit needs a {ang:.0f} deg magnetometer rotation" if ang is not None else "")
         + f": a local disturbance moves the dip by a few degrees, not {abs(dip - inclination_deg):.0f}; check "
           "--inclination or --location, or leave them out"])


def _physical_checks(norm: Normalised, rows: np.ndarray, res, q: dict, inclination_deg: float | None,
                     reference_field_g: float | None = None, field_strength: float | None = None) -> None:
    """Refuse a fit whose field, dip or alignment is physically impossible (see :mod:`ecompass.physical`)."""
    from .fit import CalibrationRefused
    from .physical import (SITE_FIELD_FACTOR, WMM_RATIO_WARN, accel_range_reason, convention_reasons,
                           field_range_reason)
    from .quality import add_reason

    reasons = convention_reasons(q, res.details or {}, inclination_deg)
    if norm.gyro is not None and len(rows) >= 20:
        from .inspect import handedness

        # The gyro settles what no magnetometer data can: whether the frame is a mirror image.
        hand = handedness(norm.t[rows], norm.down[rows], apply_calibration(norm.mag[rows], res.offset, res.matrix),
                          norm.gyro[rows])
        q["handedness"] = {k: hand[k] for k in ("checked", "ok", "agreement", "samples", "reason")}
        if hand["checked"] and not hand["ok"]:
            reasons.append("handedness (gyro): " + hand["reason"] + "; ecompass inspect suggests the axis maps "
                           "that fix it")
    measured = float(np.median(np.linalg.norm(norm.mag[rows] - res.offset, axis=1)))
    q["field_measured_g"] = measured
    why = field_range_reason(measured, norm.conventions.mag_units)
    if why and reference_field_g and 1 / SITE_FIELD_FACTOR <= measured / reference_field_g <= SITE_FIELD_FACTOR:
        # With the site's own field known, a field near it is that site's (a local anomaly, flagged below
        # by the ratio): wrong units put it 10x or more away.
        why = None
    if why:
        reasons.insert(0, "units: " + why)
    a_why = accel_range_reason(float(np.median(np.linalg.norm(norm.down[rows], axis=1))),
                               norm.conventions.accel_units, norm.conventions.accel_scale)
    if a_why:
        reasons.insert(0, "units: " + a_why)
    if "accel_convention" in norm.conventions.detected:
        from .physical import hemisphere_warning

        # Recorded, so that heading and report repeat it wherever this calibration is applied.
        south = hemisphere_warning(norm.conventions.accel_convention, inclination_deg)
        if south:
            add_reason(q, "hemisphere", south)
    if reference_field_g:
        ratio = measured / reference_field_g
        q["field_ratio_wmm"] = ratio
        if not (1 / WMM_RATIO_WARN <= ratio <= WMM_RATIO_WARN):
            add_reason(q, "field-ratio", f"field: the data measure {measured:.4f} G, {ratio:.2f} times the World "
                       f"Magnetic Model's {reference_field_g:.4f} G, and M is scaled by {1 / ratio:.2f} to the "
                       "model's: the site's field is disturbed (steel, buildings, vehicles) or the units are off")
    if field_strength and not (reference_field_g and np.isclose(field_strength, reference_field_g)):
        # A field the user gave (--field): the fit scales M to it, so a disagreement must be said.
        ratio = measured / field_strength
        q["field_ratio_given"] = ratio
        if not (1 / WMM_RATIO_WARN <= ratio <= WMM_RATIO_WARN):
            add_reason(q, "field-given", f"field: the data measure {measured:.4f} G, {ratio:.2f} times the "
                       f"--field {field_strength:.4f} G given, and M is scaled by {1 / ratio:.2f} to it: the two "
                       "disagree; check --field (Gauss, the site's total field) and the magnetometer units, or "
                       "leave --field out")
    if reasons:
        # A model too simple for the sensor is not a convention error: the title says which it is.
        title = ("the model asked for cannot fit this sensor" if all(r.startswith("model: ") for r in reasons)
                 else "the fit says the conventions or units are wrong")
        raise CalibrationRefused(title + " (nothing is fitted away)", reasons)


@dataclass
class HeadingResult:
    t: np.ndarray
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    heading_deg: np.ndarray
    unusable: int

    #: Name of the time column: ``sample`` when the file had no times (``t`` is then the sample number).
    time_name: str = "t"

    def columns(self) -> dict:
        return {self.time_name: self.t, "roll_deg": self.roll_deg, "pitch_deg": self.pitch_deg,
                "heading_deg": self.heading_deg}


def time_column(rec) -> str:
    """Output name of the time column: ``t`` (seconds) or ``sample`` when the file had no times."""
    return "t" if rec.has_time else "sample"


def compute_heading(norm: Normalised, cal: Calibration | None = None) -> HeadingResult:
    """Roll, pitch and magnetic heading for every row (NaN where unusable)."""
    mag = norm.mag if cal is None else apply_calibration(norm.mag, cal.offset, cal.matrix)
    # The kernel already gives NaN for every row valid_rows rejects (zero or
    # non-finite gravity or field) and a NaN roll where gravity is not finite.
    h, roll, pitch = attitude_deg(norm.down, mag, norm.conventions.frame)
    from .physical import MIN_FIELD_TILT_DEG, field_tilt_deg

    # A field (nearly) along gravity has no horizontal part to point north: no heading, not noise.
    h[field_tilt_deg(norm.down, mag, norm.down_sizes, norm.mag_sizes) < MIN_FIELD_TILT_DEG] = np.nan
    return HeadingResult(norm.t, roll, pitch, h, int(np.count_nonzero(np.isnan(h))))


def format_csv(columns: dict, precision: dict | None = None) -> str:
    """Columns (name -> 1-D array) as CSV text; NaN is written as ``nan``.

    See :func:`ecompass.write_columns.format_csv` (``t`` 6 decimals, others 4).
    """
    from .write_columns import format_csv as _format_csv

    return _format_csv(columns, precision)


def note_figures(norm: Normalised, out_dir: str, rows=None) -> list:
    """Write the application note's figures for these data (``calibrate --plot DIR``).

    The note works in a z-down body frame with the gravity sign, so a z-up
    body is turned about x (y and z negated) first; heading is unchanged.

    Parameters
    ----------
    norm : Normalised
    out_dir : str
        Folder for the PNG files (created if needed).
    rows : array_like, optional
        Rows to use (default: every usable row).

    Returns
    -------
    list of str
        The files written.
    """
    from .plots import write_note_figures

    ok = valid_rows(norm.down, norm.mag)
    if rows is not None:
        keep = np.zeros(len(ok), bool)
        keep[rows] = True
        ok &= keep
    flip = np.diag([1.0, -1.0, -1.0]) if norm.conventions.frame == "z-up" else np.eye(3)
    data = np.hstack([norm.down[ok] @ flip, norm.mag[ok] @ flip])
    return write_note_figures(data, data, out_dir)


def sidecar_gyro(rec, path: str | None, fusion: str = "auto", say=None):
    """The gyro of ``--gyro FILE`` for the rows of ``rec`` (file units and axes), or None.

    Without ``--gyro``, a ``<name>_gyr.csv`` beside a file with no gyro of
    its own is named in a note (via ``say``), not used.
    """
    from .io.gyro_sidecar import find_sidecar, read_gyro_sidecar

    if path:
        if rec.gyro is not None and say is not None:
            say(f"note: --gyro {path} replaces the gyro inside {rec.source}")
        tu = rec.info.get("time_units")
        from .io.time_units import SECONDS_PER

        notes = []
        gyro = read_gyro_sidecar(path, rec.t, rec.has_time,
                                 None if tu is None else (tu["unit"], SECONDS_PER[tu["unit"]]),
                                 t0_data=rec.info.get("t0_s"), notes=notes)
        if say is not None:
            for m in notes:
                say("note: " + m)
        return gyro
    if rec.gyro is None and say is not None and fusion != "off" and rec.source:
        side = find_sidecar(rec.source)
        if side:
            say(f"note: gyro table {side} seen but not used; pass --gyro {side} to fuse it "
                "(the heading is per sample without it)")
    return None


def sidecar_note(path: str, say) -> None:
    """Name a ``<name>_gyr.csv`` beside ``path`` that was not given with ``--gyro``."""
    from .io.gyro_sidecar import find_sidecar

    side = find_sidecar(path)
    if side:
        say(f"note: gyro table {side} seen but not used; pass --gyro {side} to fuse it "
            "(the heading is per sample without it)")


def parse_gyro_offset(value):
    """``--gyro-offset``: ``auto``, ``off`` or seconds."""
    if value in (None, "auto", "off"):
        return value or "auto"
    try:
        v = float(value)
    except ValueError:
        raise UserError(f"--gyro-offset {value!r}: give seconds (for example 0.012), auto or off") from None
    from .gyro_conventions import GIVEN_OFFSET_MAX_S

    if not np.isfinite(v) or abs(v) > GIVEN_OFFSET_MAX_S:
        raise UserError(f"--gyro-offset {value!r}: give a finite offset within +-{GIVEN_OFFSET_MAX_S:g} s")
    return v


def motor_input(rec, kind: str, telemetry=None, battery: int | None = None) -> np.ndarray:
    """Battery current (A) or throttle (0..1) of the log at each magnetometer sample of ``rec``.

    Parameters
    ----------
    rec : Recording
        As read (``rec.t + rec.info["t0_s"]`` is the log's clock).
    kind : {"current", "throttle"}
    telemetry : ecompass.io.telemetry.Telemetry, optional
        Already read telemetry (default: read it from ``rec.source``).
    battery : int, optional
        Battery instance of the current (``calibrate --battery``; default: 0, else the only one).
    """
    return motor_series(rec, kind, telemetry, battery)[0]


def motor_series(rec, kind: str, telemetry=None, battery: int | None = None):
    """:func:`motor_input`, with the series it came from and the telemetry's notes.

    Returns
    -------
    u : numpy.ndarray, shape (N,)
    series : ecompass.io.telemetry.Series
        Its ``source`` and battery ``instance`` go into ``details.motor``.
    notes : list of str
        What was detected (which battery, which topic) and the option that overrides it.
    """
    from .io.telemetry import read_telemetry

    if battery is not None and kind != "current":
        raise UserError(f"--battery {battery}: a battery is chosen for --motor current only")
    tel = telemetry if telemetry is not None else read_telemetry(rec.source, battery)
    s = tel.series(kind)
    if s is None:
        what = {"current": "battery current (ULog battery_status.current_a, DataFlash BAT.Curr or CURR.Curr)",
                "throttle": "throttle (ULog actuator_controls_0 or actuator_motors, DataFlash CTUN.ThO or RCOU)"}
        other = "throttle" if kind == "current" else "current"
        raise UserError(f"{rec.source}: --motor {kind}: the log has no {what[kind]}; try --motor {other}")
    u = s.at(rec.t + float(rec.info.get("t0_s", 0.0)))
    if np.isfinite(u).sum() < 50:
        raise UserError(f"{rec.source}: --motor {kind}: {s.source} does not overlap the magnetometer samples "
                        f"({int(np.isfinite(u).sum())} samples have a value)")
    return u, s, list(tel.notes)


def _with_source(run: CalibrationRun, series) -> CalibrationRun:
    """Record where the current or throttle came from in ``details.motor`` (the battery an export needs)."""
    if series is not None:
        m = run.calibration.extra["motor"]
        m["source"] = series.source
        if m["kind"] == "current" and series.instance is not None:
            m["battery"] = int(series.instance)
    return run


def calibrate_motor(run: CalibrationRun, u: np.ndarray, kind: str, source=None,
                    **calibrate_options) -> CalibrationRun:
    """Add the motor-interference fit to a calibration run (``calibrate --motor``).

    The interference biases a static fit (it looks like a field that moves
    with the vehicle), so the fit is done in three steps: the interference is
    fitted with the static calibration's parameters (:mod:`ecompass.fit.motor`);
    the static calibration, model selection included, is redone on the field
    with that interference removed; and the interference is fitted again
    jointly with the new static parameters. When no component of the first
    estimate stands out of its uncertainty (3 sigma), the first joint fit is
    kept: an undetectable interference cannot have biased the static fit. The file keeps the fit under
    ``details.motor`` with the static values it started from.

    Parameters
    ----------
    run : CalibrationRun
        The static calibration of the same data.
    u : numpy.ndarray, shape (N,)
        Current (A) or throttle (0..1) at each normalised sample.
    kind : {"current", "throttle"}
    source : ecompass.io.telemetry.Series, optional
        The series ``u`` came from: its name and battery instance go into ``details.motor``.
    **calibrate_options
        The options of the static run (``model``, ``field_strength``,
        ``inclination_deg``, ``align``, ``segment``), for the second static fit.
    """
    from dataclasses import replace

    norm = run.normalised
    u = np.asarray(u, float)
    ok = valid_rows(norm.down, norm.mag) & np.isfinite(u)

    def joint(cal):
        return _joint_motor(norm, u, kind, cal)

    first = joint(run.calibration)
    significant = bool(np.any(np.abs(first.coefficients) > 3.0 * first.sigma))
    if not significant:
        # An interference within its own noise cannot have biased the static fit: no second fit.
        return _with_source(_with_motor(run, run.calibration, first), source)
    cleaned = replace(norm, mag=np.where(ok[:, None], norm.mag - np.outer(np.nan_to_num(u), first.coefficients),
                                         np.nan))
    run2 = calibrate(cleaned, messages=run.messages, **calibrate_options)
    return _with_source(_with_motor(run2, run2.calibration, joint(run2.calibration), run.residual_before_pct),
                        source)


def _joint_motor(norm: Normalised, u: np.ndarray, kind: str, cal: Calibration):
    """The interference fitted jointly with the free parameters of ``cal`` on ``norm`` (``fit.motor.fit_motor``)."""
    from .fit.motor import fit_motor

    ok = valid_rows(norm.down, norm.mag) & np.isfinite(u)
    gyro = None if norm.gyro is None else norm.gyro[ok]
    return fit_motor(norm.down[ok], norm.mag[ok], u[ok], kind, cal.offset, cal.matrix, cal.field_strength,
                     cal.model, gyro)


def calibrate_motor_first(norm: Normalised, u: np.ndarray, kind: str, k0: np.ndarray,
                          source=None, **calibrate_options) -> CalibrationRun:
    """The static and motor-interference fit of a log whose static fit alone is refused.

    A strong interference (a field that moves with the current) can bend a
    static fit until its physical checks refuse it (a misalignment, a dip
    that varies). With a first estimate ``k0`` of the interference (for
    example fitted on the autopilot's own corrected field), the static fit is
    redone on the field with ``k0 u`` removed, and :func:`calibrate_motor`
    then fits the interference jointly on the field as measured, so ``k0``
    is only a starting point.

    Parameters
    ----------
    norm : Normalised
        The field as measured (raw), Gauss.
    u : numpy.ndarray, shape (N,)
        Current (A) or throttle (0..1) at each sample.
    kind : {"current", "throttle"}
    k0 : numpy.ndarray, shape (3,)
        First estimate of the interference, Gauss per unit of ``u``.
    **calibrate_options
        As for :func:`calibrate`.

    Raises
    ------
    ecompass.fit.CalibrationRefused
        When the static fit is refused with ``k0 u`` removed too.
    """
    from dataclasses import replace

    u = np.asarray(u, float)
    ok = valid_rows(norm.down, norm.mag) & np.isfinite(u)
    cleaned = replace(norm, mag=np.where(ok[:, None], norm.mag - np.outer(np.nan_to_num(u), k0), np.nan))
    static = calibrate(cleaned, **calibrate_options)
    # The static fit is already free of (most of) the interference: one joint refinement, no second static fit.
    return _with_source(_with_motor(replace(static, normalised=norm), static.calibration,
                                    _joint_motor(norm, u, kind, static.calibration)), source)


def _with_motor(run: CalibrationRun, cal: Calibration, mf, residual_before_pct=None) -> CalibrationRun:
    """``run`` with the jointly refined calibration and ``details.motor``."""
    q = dict(cal.quality)
    q["report_lines"] = list(q.get("report_lines", [])) + mf.lines()
    extra = dict(cal.extra or {}, motor=mf.to_dict())
    new = Calibration(offset=mf.offset, matrix=mf.matrix, model=cal.model, conventions=cal.conventions,
                      field_strength=cal.field_strength, residual_pct=mf.residual_after_pct, samples=cal.samples,
                      quality=q, extra=extra)
    before = run.residual_before_pct if residual_before_pct is None else residual_before_pct
    return CalibrationRun(new, before, run.messages, run.normalised, run.segments, run.rows, run.fit)
