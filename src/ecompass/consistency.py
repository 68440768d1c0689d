"""A calibration and the data it is applied to must agree, or ecompass says so.

``ecompass heading FILE --cal CAL`` combines two of the user's inputs. Each
carries conventions: the calibration those of the file it was fitted on
(recorded in it), the data file its format's documented ones or what its
data show. This module decides which conventions the heading file is read
with, attaches the calibration to the axes the file is read in, and checks
the result after applying it:

* **Units.** A format's documented units (a ULog's Gauss, a ROS bag's Tesla)
  win over the calibration's. A text file's units are detected as for
  ``calibrate`` and compared with the calibration's; they may differ (a
  calibration is stored in Gauss, so only the file's own units matter), and
  the note says so. Milligauss cannot be told from microtesla by magnitude,
  so there the calibration's milligauss is kept.
* **Axes.** The calibration is fitted in the body axes of its own axis maps.
  Maps given at heading time that differ from them transform it exactly:
  with ``Q = P_new P_calᵀ`` (the same for both sensors) ``b' = Q b`` and
  ``M' = Q M Qᵀ``. Maps that change how the magnetometer sits relative to
  the accelerometer cannot be the same sensor's and are refused.
* **After applying,** the median ``|m_cal|`` must match the calibration's
  ``field_strength`` (:data:`FIELD_REFUSE_RATIO`, :data:`FIELD_WARN_RATIO`),
  the field must dip the same way as in the calibration, and a dip spread far
  beyond the calibration's is flagged.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .calfile import Calibration
from .conventions import (TO_GAUSS, MagUnits, board_axes, detect_accel_units, detect_mag_units, format_axes,
                          parse_axes)
from .errors import UserError
from .quality import dip_angles_deg
from .rows import row_finite
from .recording import Recording

#: Refuse when median |m_cal| / field_strength is beyond this factor (either way). Unit mistakes
#: are factors of 10 or more; a field 1.5 times off is more than a sensor's drift or a local
#: disturbance leaves, and a calibration made at the site of use is then the remedy.
FIELD_REFUSE_RATIO = 1.5
#: Warn beyond this factor: more than a site change or the sensor's own drift explains.
FIELD_WARN_RATIO = 1.15
#: |dip| (degrees) from which the sign of the dip angle is trusted.
DIP_SIGN_MIN_DEG = 10.0
#: Warn when the quasi-static dip spread exceeds the calibration's by this factor and this margin.
DIP_SPREAD_FACTOR = 2.0
DIP_SPREAD_MARGIN_DEG = 3.0
#: Refuse when the robust spread of |m_cal| (1.4826 MAD / median, %) exceeds the calibration's
#: residual by this factor and this margin: the calibration does not fit the data (other axes,
#: another sensor). The MAD ignores a disturbance in part of the file (BROAD trial 32's magnet:
#: 3.7 % against 2.7 %), while a calibration applied in the wrong axes leaves 20 % and more.
MAG_SPREAD_FACTOR = 3.0
MAG_SPREAD_MARGIN_PCT = 6.0
#: Quasi-static: |a| within this fraction of 1 g.
STATIC_TOL = 0.05

UNIT_KEYS = ("accel_units", "mag_units")
OTHER_KEYS = ("accel_convention", "frame")
AXIS_KEYS = ("accel_axes", "mag_axes")


def heading_conventions(rec: Recording, cal: Calibration, given: dict, cal_path: str = "the calibration"
                        ) -> tuple[dict, list]:
    """Conventions to read a heading file with, given its calibration.

    Parameters
    ----------
    rec : Recording
        The heading file as read (file axes and units).
    cal : Calibration
        The calibration to apply; its ``conventions`` are those it was fitted with.
    given : dict
        Convention options the user gave (``None`` or missing = not given).
    cal_path : str
        Name of the calibration file for the notes.

    Returns
    -------
    options : dict
        Convention options for :func:`ecompass.normalise.normalise`.
    notes : list of str
        One line for each place where the file's conventions and the calibration's differ.
    """
    cc = cal.conventions
    fmt = rec.conventions or {}
    opts = {k: v for k, v in given.items() if v is not None}
    notes = []
    name = rec.format or "file"
    for key, skey in (("accel_units", "accel_scale"), ("mag_units", "mag_scale")):
        # A format's documented units are physical (scale 1); a text file has the calibration's scale.
        if skey not in opts:
            opts[skey] = 1.0 if key in fmt else getattr(cc, skey, 1.0)
    for key in UNIT_KEYS:
        if key in opts and opts[key] != "auto":
            continue
        theirs = getattr(cc, key)
        if key in fmt and opts.get(key) != "auto":
            if fmt[key] != theirs:
                notes.append(f"{key.replace('_', '-')}: the {name} format's {fmt[key]} are used; {cal_path} was "
                             f"fitted on {theirs} data (it is stored in Gauss and g, so only this file's own "
                             "units matter)")
            opts[key] = fmt[key]
            continue
        data = rec.mag / opts["mag_scale"] if key == "mag_units" else rec.accel / opts["accel_scale"]
        det = (detect_mag_units if key == "mag_units" else detect_accel_units)(data)
        mine = det.value
        if key == "mag_units" and theirs == MagUnits.MG.value and mine == MagUnits.UT.value:
            # Their magnitudes are the same for the Earth's field: the calibration says which.
            mine = theirs
            notes.append(f"mag-units: mgauss, as in {cal_path} (a field of {det.reason.split('= ')[-1]} "
                         "is microtesla or milligauss; magnitude cannot tell them apart); override with --mag-units")
        elif mine != theirs:
            notes.append(f"{key.replace('_', '-')}: this file reads as {mine} ({det.reason}) but {cal_path} was "
                         f"fitted on {theirs} data; this file's {mine} are used (the calibration is stored in "
                         f"Gauss and g); override with {det.override}")
        else:
            notes.append(f"{key.replace('_', '-')}: detected {mine} ({det.reason}), as in {cal_path}")
        opts[key] = mine
    for key in OTHER_KEYS + AXIS_KEYS:
        if key in opts and opts[key] != "auto":
            continue
        if key in fmt and opts.get(key) != "auto":
            opts[key] = fmt[key]
        elif key in opts:           # "auto": detect anew
            continue
        else:
            # The calibration records its maps with its --forward composed in; normalise composes
            # the forward axis (the calibration's unless given) again.
            opts[key] = board_axes(getattr(cc, key), cc.forward) if key in AXIS_KEYS else getattr(cc, key)
    if opts.get("forward") in (None, "auto"):
        opts["forward"] = cc.forward
    if "accel_convention" in fmt and fmt["accel_convention"] != cc.accel_convention \
            and given.get("accel_convention") is None:
        notes.append(f"accel-convention: the {name} format's {fmt['accel_convention']} is used; {cal_path} was "
                     f"fitted on {cc.accel_convention} data")
    _compare_detected(rec, cal, given, opts, cal_path)
    return opts, notes


def _compare_detected(rec: Recording, cal: Calibration, given: dict, opts: dict, cal_path: str) -> None:
    """Refuse a text file whose own axes or sign (as ``inspect`` finds them) differ from the calibration's.

    Only where neither the user nor the format fixes them: a calibration of one copy of a
    recording applied to a copy in another chip's axes or sign would otherwise be applied in
    the wrong axes with no word.
    """
    if "mag_axes" in (rec.conventions or {}) or given.get("mag_axes") not in (None, "auto"):
        return
    from .inspect import inspect_recording

    cc = cal.conventions
    conv = {k: opts[k] for k in ("accel_units", "mag_units", "mag_scale", "accel_scale", "accel_axes") if k in opts}
    if given.get("accel_convention") not in (None, "auto"):
        conv["accel_convention"] = given["accel_convention"]
    # The calibration's own dip says which hemisphere the sensor was in (inspect would assume the north).
    dip = (cal.quality or {}).get("dip_deg")
    incl = float(dip) if isinstance(dip, (int, float)) and not isinstance(dip, bool) and np.isfinite(dip) else None
    try:
        ins = inspect_recording(rec, inclination_deg=incl, **conv)
    except UserError:
        return              # too few rows to tell; the checks after applying still run
    what = f"{rec.source}: ecompass inspect finds"
    fix = ("give --mag-axes and --accel-convention to say which is right, or use the calibration made for "
           "data like these")
    cal_mag, cal_acc = board_axes(cc.mag_axes, cc.forward), board_axes(cc.accel_axes, cc.forward)
    if not ins.mag_axes_ambiguous and ins.mag_axes != cal_mag and ins.accel_axes == cal_acc:
        raise UserError(f"{what} the magnetometer in axes {ins.mag_axes} (gravity-field angle spread "
                        f"{ins.angle_spread_deg:.2f} deg), but {cal_path} was fitted with --mag-axes {cal_mag}; "
                        + fix)
    if given.get("accel_convention") in (None, "auto") and ins.accel_convention != cc.accel_convention \
            and abs(ins.dip_deg) >= 10.0 and ins.mag_axes == cal_mag:
        raise UserError(f"{what} the accelerometer sign {ins.accel_convention} (dip angle {ins.dip_deg:+.1f} deg), "
                        f"but {cal_path} was fitted with --accel-convention {cc.accel_convention}; " + fix)


#: Rows the check of a file's own axes looks at (evenly spaced): enough for the dip spread and inspect.
OWN_AXES_ROWS = 20000


def check_own_axes(rec: Recording, norm, given: dict) -> None:
    """Refuse a heading without a calibration when the file's own magnetometer axes are not the accelerometer's.

    Without a calibration nothing else compares the two sensors' axes, and a swapped or mirrored map
    gives a wrong heading everywhere. Only where neither the user nor the format fixes the map, and only
    when the dip angle of the file's own axes varies by more than a right map allows
    (:data:`ecompass.physical.MAX_DIP_SPREAD_DEG`, cheap), is the axis search of ``ecompass inspect``
    run, on at most :data:`OWN_AXES_ROWS` rows; it refuses when that search finds another map
    unambiguously.

    Parameters
    ----------
    rec : Recording
        The file as read (file axes and units).
    norm : ecompass.normalise.Normalised
        ``rec`` normalised as the heading will use it.
    given : dict
        Convention options the user gave (``None`` or missing = not given).
    """
    from .physical import MAX_DIP_SPREAD_DEG

    if "mag_axes" in (rec.conventions or {}) or given.get("mag_axes") not in (None, "auto") or len(rec) < 20:
        return
    rows = np.linspace(0, len(rec) - 1, min(len(rec), OWN_AXES_ROWS)).astype(int)
    rows = rows[np.concatenate(([True], rows[1:] != rows[:-1]))]     # np.unique of sorted rows, no numpy.ma
    down, mag = norm.down[rows], norm.mag[rows]
    still = np.all(np.isfinite(down), axis=1) & np.all(np.isfinite(mag), axis=1) \
        & (np.abs(np.linalg.norm(down, axis=1) - 1.0) < STATIC_TOL) & (np.linalg.norm(mag, axis=1) > 0)
    if np.count_nonzero(still) < 20:
        return
    spread = float(np.std(dip_angles_deg(down[still], mag[still])))
    if spread <= MAX_DIP_SPREAD_DEG:
        return
    from .inspect import inspect_recording

    nc = norm.conventions
    conv = {"accel_units": nc.accel_units, "mag_units": nc.mag_units, "accel_scale": nc.accel_scale,
            "mag_scale": nc.mag_scale, "accel_axes": board_axes(nc.accel_axes, nc.forward)}
    if given.get("accel_convention") not in (None, "auto"):
        conv["accel_convention"] = given["accel_convention"]
    try:
        ins = inspect_recording(rec.subset(rows), **conv)
    except UserError:
        return
    own = board_axes(nc.mag_axes, nc.forward)
    if ins.mag_axes_ambiguous or ins.mag_axes == own:
        return
    flags = f"--mag-axes {ins.mag_axes} --accel-convention {ins.accel_convention}"
    if ins.accel_axes != conv["accel_axes"]:
        flags += f" --accel-axes {ins.accel_axes}"          # the gyro's handedness fix
    why = (f"{rec.source}: the magnetometer's axes are not the accelerometer's: with the file's own --mag-axes "
           f"{own} the dip angle varies by {spread:.1f} deg (std; a right map leaves under "
           f"{MAX_DIP_SPREAD_DEG:.0f} deg)")
    if ins.accel_convention == "gravity" and given.get("accel_convention") in (None, "auto"):
        # Negating both sensors keeps every dip and every turn (the gyro's too): the mirrored map with the
        # sign real sensors have fits as well.
        mirror = format_axes(-parse_axes(ins.mag_axes))
        raise UserError(f"{why}; ecompass inspect finds {flags}, or, as well, the mirrored --mag-axes {mirror} "
                        "--accel-convention specific-force (what real accelerometers read; two columns swapped "
                        "look like this); the data cannot tell them apart (negating both sensors keeps every dip "
                        "and turn), so every heading would be wrong or mirrored: give the right --mag-axes and "
                        "--accel-convention")
    raise UserError(f"{why}, and ecompass inspect finds {flags} (gravity-field angle spread "
                    f"{ins.angle_spread_deg:.2f} deg); every heading would be wrong: give {flags} (or calibrate "
                    "first: it detects them)")


def calibration_in_axes(cal: Calibration, accel_axes: str, mag_axes: str, cal_path: str = "the calibration",
                        forward: str | None = None) -> tuple[Calibration, str | None]:
    """Express a calibration in the body axes of other axis maps, exactly, or refuse.

    A calibration ``m_cal = M (m - b)`` fitted with maps ``A`` (``body = P_A
    file``) holds in maps ``B`` as ``b' = Q b`` and ``M' = Q M Qᵀ`` with ``Q =
    P_B P_Aᵀ``, provided that ``Q`` is the same for the accelerometer and the
    magnetometer: otherwise the new maps put the two sensors in a different
    relation from the one the calibration measured, which no transformation
    makes true.

    Parameters
    ----------
    cal : Calibration
        Offset in Gauss, matrix dimensionless, in the axes of ``cal.conventions``.
    accel_axes, mag_axes : str
        Axis maps the data are read with (see :func:`ecompass.conventions.parse_axes`), ``--forward``
        composed in, as the calibration records its own.
    cal_path : str
        Name of the calibration file for messages.
    forward : str, optional
        The data's ``--forward`` axis (recorded in the turned calibration; default the calibration's).

    Returns
    -------
    calibration : Calibration
        ``cal`` itself when the maps are the calibration's, else a transformed copy whose
        conventions record the new maps.
    note : str or None
        What was transformed.

    Raises
    ------
    UserError
        When the maps change the magnetometer-to-accelerometer relation.
    """
    cc = cal.conventions
    pa_cal, pm_cal = parse_axes(cc.accel_axes, f"{cal_path}: accel_axes"), parse_axes(cc.mag_axes, f"{cal_path}: mag_axes")
    pa, pm = parse_axes(accel_axes, "--accel-axes"), parse_axes(mag_axes, "--mag-axes")
    if np.array_equal(pa, pa_cal) and np.array_equal(pm, pm_cal):
        return cal, None
    qa, qm = pa @ pa_cal.T, pm @ pm_cal.T
    if not np.array_equal(qa, qm):
        raise UserError(
            f"--accel-axes {accel_axes} --mag-axes {mag_axes}: these maps put the magnetometer in a different "
            f"relation to the accelerometer than {cal_path} (fitted with --accel-axes {cc.accel_axes} --mag-axes "
            f"{cc.mag_axes}); a calibration holds only for the sensors as they were fitted: give maps that turn "
            "both sensors alike, or calibrate again with these maps")
    q = qa
    conv = dataclasses.replace(cc, accel_axes=format_axes(pa), mag_axes=format_axes(pm), detected={},
                               forward=forward or cc.forward)
    segs = cal.segments
    if segs:
        segs = dict(segs, spans=[dict(s, offset=(q @ np.asarray(s["offset"], float)).tolist(),
                                      matrix=(q @ np.asarray(s["matrix"], float) @ q.T).tolist())
                                 if s.get("calibrated") else s for s in segs["spans"]])
    new = dataclasses.replace(cal, offset=q @ np.asarray(cal.offset, float),
                              matrix=q @ np.asarray(cal.matrix, float) @ q.T, conventions=conv, segments=segs)
    fw = "" if conv.forward == cc.forward else f" (--forward {cc.forward} -> {conv.forward})"
    note = (f"{cal_path} was fitted with --accel-axes {cc.accel_axes} --mag-axes {cc.mag_axes}; it is turned "
            f"exactly into --accel-axes {format_axes(pa)} --mag-axes {format_axes(pm)}{fw} "
            f"(b' = Q b, M' = Q M Q^T with Q = {format_axes(q)})")
    return new, note


def _ratio_cause(ratio: float, mag_units: str) -> str:
    """The likeliest cause of a field ratio: a units factor if one fits, else the wrong file or sensor.

    ``ratio`` is the raw field's median magnitude over the calibration's field
    strength: a units mistake scales it, while the offset would not.
    """
    here = TO_GAUSS[MagUnits(mag_units)]
    for u in MagUnits:
        if u.value == mag_units:
            continue
        r = ratio * TO_GAUSS[u] / here
        if 1 / FIELD_REFUSE_RATIO <= r <= FIELD_REFUSE_RATIO:
            return (f"the file is probably in {u.value}, not {mag_units}: give --mag-units {u.value}")
    return ("the calibration is probably for another sensor or board, or the distortion has changed: "
            "use that sensor's calibration file, or calibrate again with this one")


def check_applied(down: np.ndarray, mag_cal: np.ndarray, cal: Calibration, mag_units: str,
                  source: str, cal_path: str = "the calibration", mag_raw: np.ndarray | None = None,
                  inclination_deg: float | None = None) -> list:
    """Compare calibrated data with what the calibration promises; refuse or warn.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, g, body axes.
    mag_cal : numpy.ndarray, shape (N, 3)
        Calibrated field, Gauss, body axes.
    cal : Calibration
        Its ``field_strength`` (Gauss) and ``quality`` (``dip_deg``, ``dip_spread_deg``, degrees) are compared.
    mag_units : str
        Units the file was read in (named in the message).
    source, cal_path : str
        The data file and the calibration file, for messages.
    mag_raw : numpy.ndarray, shape (N, 3), optional
        The field before the calibration, Gauss, to name a units mistake.
    inclination_deg : float, optional
        The site's inclination (``--location`` or ``--inclination``), degrees, positive down: the
        field must dip the same way, or every heading is mirrored.

    Returns
    -------
    list of str
        Warnings (without the ``warning:`` prefix).

    Raises
    ------
    UserError
        Field strength beyond :data:`FIELD_REFUSE_RATIO`, or the field dipping the other way (from the
        calibration's dip or the site's inclination).
    """
    down = np.asarray(down, float)
    mag_cal = np.asarray(mag_cal, float)
    warnings = []
    ok = row_finite(down) & row_finite(mag_cal)
    norm = np.linalg.norm(mag_cal[ok], axis=1)
    ok_n = norm > 0
    fs = float(cal.field_strength)
    if not ok_n.any():
        return warnings
    med = float(np.median(norm[ok_n]))
    if np.isfinite(fs) and fs > 0:
        ratio = med / fs
        what = (f"{source}: after {cal_path} the field is {med:.4g} G (median), {ratio:.3g} times the "
                f"{fs:.4g} G the calibration was fitted to")
        if not (1 / FIELD_REFUSE_RATIO <= ratio <= FIELD_REFUSE_RATIO):
            raw = ratio
            if mag_raw is not None:
                rn = np.linalg.norm(np.asarray(mag_raw, float)[ok], axis=1)
                rn = rn[np.isfinite(rn) & (rn > 0)]
                raw = float(np.median(rn)) / fs if rn.size else ratio
            raise UserError(f"{what}; {_ratio_cause(raw, mag_units)}")
        if not (1 / FIELD_WARN_RATIO <= ratio <= FIELD_WARN_RATIO):
            warnings.append(f"{what}: more than a change of site explains; check that the calibration is this "
                            "sensor's and that the distortion has not changed")
    else:
        warnings.append(f"{cal_path} records no field strength, so the field after applying it is not checked")
    spread = 100.0 * 1.4826 * float(np.median(np.abs(norm[ok_n] - med))) / med
    ref_r = float(cal.residual_pct)
    if np.isfinite(ref_r) and spread > max(MAG_SPREAD_FACTOR * ref_r, ref_r + MAG_SPREAD_MARGIN_PCT):
        raise UserError(f"{source}: after {cal_path} the field magnitude varies by {spread:.1f} % (robust spread) "
                        f"against {ref_r:.1f} % in the calibration: it does not fit these data; the axis maps or "
                        "the sign differ from the calibration's, or it is another sensor's (ecompass inspect shows "
                        "the file's own conventions)")
    q = cal.quality or {}
    if inclination_deg is None:
        for r in q.get("reasons") or []:
            if isinstance(r, dict) and r.get("code") == "hemisphere":
                warnings.append(f"{cal_path}: " + str(r.get("text")))
    an = np.linalg.norm(down, axis=1)
    static = ok & (np.abs(an - 1.0) < STATIC_TOL) & (np.linalg.norm(mag_cal, axis=1) > 0)
    if static.sum() >= 10:
        dips = dip_angles_deg(down[static], mag_cal[static])
        dip = float(np.median(dips))
        ref = q.get("dip_deg")
        if isinstance(ref, (int, float)) and np.isfinite(ref) and abs(ref) >= DIP_SIGN_MIN_DEG \
                and abs(dip) >= DIP_SIGN_MIN_DEG and np.sign(ref) != np.sign(dip):
            raise UserError(
                f"{source}: the field dips {dip:+.1f} deg here but {ref:+.1f} deg in {cal_path}: the "
                "accelerometer sign or the axis maps disagree with the calibration's; check --accel-convention "
                "and --accel-axes/--mag-axes (ecompass inspect shows what the data say)")
        if inclination_deg is not None and abs(inclination_deg) >= DIP_SIGN_MIN_DEG \
                and abs(dip) >= DIP_SIGN_MIN_DEG and np.sign(inclination_deg) != np.sign(dip):
            sign = cal.conventions.accel_convention
            raise UserError(
                f"{source}: the field dips {dip:+.1f} deg here with {cal_path}'s accelerometer sign ({sign}), but "
                f"{inclination_deg:+.1f} deg at the site given: every heading would be mirrored; the sign is "
                "wrong (a sign detected without the site assumes the northern hemisphere): calibrate again "
                "with --location LAT,LON (or the right --accel-convention)")
        ref_s = q.get("dip_spread_deg")
        spread = float(np.std(dips))
        if isinstance(ref_s, (int, float)) and np.isfinite(ref_s) and \
                spread > max(DIP_SPREAD_FACTOR * ref_s, ref_s + DIP_SPREAD_MARGIN_DEG):
            warnings.append(f"{source}: the dip angle varies by {spread:.1f} deg (std, {int(static.sum())} "
                            f"quasi-static samples) against {ref_s:.1f} deg in {cal_path}: a disturbance, another "
                            "sensor, or wrong axis maps; headings may be off")
    return warnings
