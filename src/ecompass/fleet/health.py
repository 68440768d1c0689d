"""One log's compass health: the rows of ``ecompass fleet``, one per magnetometer instance.

For each instance the log is read twice: the field as the autopilot corrected
it (ULog ``vehicle_magnetometer``/``sensor_combined``, DataFlash ``MAG`` as
stored) and the raw field (ULog ``sensor_mag``, DataFlash with the onboard
correction undone). The onboard field is compared with the World Magnetic Model
at the log's own GPS position and date, and checked for steadiness; the raw
field gets a fresh ecompass calibration and, where the log has battery current
or throttle, the motor-interference fit; the heading is compared with the gyro's
yaw. Each check is graded with :mod:`ecompass.fleet.limits`.

:func:`log_health` never raises: a log that cannot be read becomes one row with
``verdict = "unreadable"`` and the error in words.
"""
from __future__ import annotations

import hashlib
import os
import time

import numpy as np

from .. import io
from ..apply import apply_calibration
from ..errors import UserError
from ..normalise import normalise
from . import checks
from .limits import LIMITS, grade, worst

#: Formats whose axes and signs the format itself fixes (body FRD): an upward field there is the southern
#: hemisphere, never a sign error.
FIXED_AXES = ("ulog", "dataflash")
#: Magnetometer instances tried per log.
MAX_INSTANCES = 4
#: Below these a log is too short to judge (warn): the fits and the gyro check need turns.
MIN_SAMPLES = 100
MIN_DURATION_S = 5.0


def file_hash(path: str, chunk: int = 1 << 20) -> str:
    """SHA-256 of the file's content, hex (the fleet's resume key); of a folder (a rosbag2 recording), of its
    files' names and contents in name order."""
    h = hashlib.sha256()
    if os.path.isdir(path):
        files = sorted(os.path.relpath(os.path.join(r, f), path) for r, _, fs in os.walk(path) for f in fs)
    else:
        files = [None]
    for rel in files:
        if rel is not None:
            h.update(rel.encode() + b"\0")
        with open(path if rel is None else os.path.join(path, rel), "rb") as f:
            while True:
                b = f.read(chunk)
                if not b:
                    break
                h.update(b)
    return h.hexdigest()


def _format(path: str) -> str:
    try:
        found = io.sniff(path)
    except UserError:
        found = None
    if found:
        return found[0]
    ext = os.path.splitext(path)[1].lower()
    return io.READERS.get(ext, ("table",))[0]


def base_row(path: str, digest: str, fmt: str) -> dict:
    return {"file": os.path.abspath(path), "hash": digest, "format": fmt, "instance": None,
            "size_bytes": os.path.getsize(path) if os.path.exists(path) else None}


def log_health(path: str, digest: str | None = None, model: str = "auto") -> list:
    """Health rows of one log (one per magnetometer instance); never raises.

    Parameters
    ----------
    path : str
        Log file.
    digest : str, optional
        Its content hash (computed when not given).
    model : str
        Calibration model for the fresh ecompass calibration (``auto`` by default).

    Returns
    -------
    list of dict
        Rows with the fields of :data:`ecompass.fleet.schema.SCHEMA`; a log that
        cannot be read is one row with ``verdict = "unreadable"`` and ``error``.
    """
    t0 = time.perf_counter()
    try:
        digest = digest or file_hash(path)
    except OSError as e:
        return [dict(base_row(path, "", "unknown"), verdict="unreadable", reasons=[f"cannot read: {e.strerror}"],
                     error=f"{path}: cannot read ({e.strerror})")]
    fmt = _format(path)
    try:
        rows = _log_health(path, digest, fmt, model)
    except UserError as e:
        rows = [dict(base_row(path, digest, fmt), verdict="unreadable", reasons=[str(e)], error=str(e))]
    except Exception as e:  # a reader's or fit's own bug must not stop a fleet: it is this log's row
        msg = f"{path}: internal error {type(e).__name__}: {str(e).strip().splitlines()[0] if str(e).strip() else ''}"
        rows = [dict(base_row(path, digest, fmt), verdict="unreadable", reasons=[msg], error=msg)]
    dt = time.perf_counter() - t0
    for r in rows:
        r["seconds"] = dt / len(rows)
        r.setdefault("read_s", dt / len(rows))
        r.setdefault("calibrate_s", 0.0)
        r["report_s"] = max(0.0, r["seconds"] - r["read_s"] - r["calibrate_s"])
    return rows


def _instances(path: str, fmt: str, first, tel) -> list:
    if fmt == "dataflash":
        return [int(i) for i in first.info.get("compass_instances", [0])][:MAX_INSTANCES] or [0]
    if fmt != "ulog":
        return [0]
    out = [0]
    for i in range(1, MAX_INSTANCES):
        try:
            io.read(path, instance=i)
        except UserError:
            break
        out.append(i)
    return out


def _log_health(path: str, digest: str, fmt: str, model: str) -> list:
    from ..io.telemetry import Telemetry, read_telemetry

    clock = {"read": 0.0, "calibrate": 0.0}
    t = time.perf_counter()
    first = io.read(path)
    notes = []
    try:
        tel = read_telemetry(path)
    except UserError as e:
        tel = Telemetry(notes=[f"telemetry unreadable: {e}"])
    notes += tel.notes
    insts = _instances(path, fmt, first, tel)
    clock["read"] += time.perf_counter() - t
    rows = []
    for inst in insts:
        t = time.perf_counter()
        onboard = first if inst == 0 else io.read(path, instance=inst)
        clock["read"] += time.perf_counter() - t
        rows.append(_instance_row(path, digest, fmt, inst, onboard, tel, model, list(notes), clock))
    return rows


def _raw(path: str, fmt: str, inst: int, onboard):
    """The raw field's recording, or (None, why) when the log has none."""
    try:
        if fmt == "dataflash":
            return io.read(path, instance=inst, raw_mag=True), ""
        if fmt == "ulog":
            if str(onboard.info.get("topics", {}).get("mag", "")).startswith("sensor_mag"):
                return onboard, ""
            return io.read(path, instance=inst, mag_topic="sensor_mag"), ""
    except UserError as e:
        return None, f"no raw field ({e}); the ecompass calibration is fitted on top of the onboard one"
    return onboard, ""


def _onboard_offset_mg(fmt: str, params: dict, inst: int, device_id: int | None = None):
    """The onboard hard-iron offsets as logged, mG (ArduPilot's sign turned to ecompass's ``b``), and their names.

    PX4 keeps a calibration in the slot ``n`` whose ``CAL_MAGn_ID`` is the
    magnetometer's device id (``device_id``, from the log's ``sensor_mag`` or
    ``vehicle_magnetometer``), which need not be the instance number; without a
    device id the slot is the instance. ArduPilot's ``COMPASS_OFSn`` follow the
    compass instance.
    """
    if fmt == "dataflash":
        n = "" if inst == 0 else str(inst + 1)
        names = [f"COMPASS_OFS{n}_{a}" for a in "XYZ"]
        if all(k in params for k in names):
            return -np.array([params[k] for k in names], float), f"COMPASS_OFS{n}_X/Y/Z"
    if fmt == "ulog":
        slot, how = inst, f"slot {inst}: no device id in the log, the instance's"
        if device_id is not None:
            # PX4 stores the uint32 device id in an int32 parameter: compare modulo 2^32.
            slots = sorted(int(k[7:-3]) for k, v in params.items() if k.startswith("CAL_MAG") and k.endswith("_ID")
                           and k[7:-3].isdigit() and (int(v) & 0xFFFFFFFF) == device_id)
            if not slots:
                return None, ""
            slot, how = slots[0], f"CAL_MAG{slots[0]}_ID = device {device_id}"
        names = [f"CAL_MAG{slot}_{a}OFF" for a in "XYZ"]
        if all(k in params for k in names):
            return np.array([params[k] for k in names], float) * 1000.0, f"CAL_MAG{slot}_X/Y/ZOFF, {how}"
    return None, ""


def _onboard_motor(fmt: str, params: dict) -> str:
    if fmt == "dataflash" and "COMPASS_MOTCT" in params:
        return {0: "off", 1: "throttle", 2: "current"}.get(int(params["COMPASS_MOTCT"]), "unknown")
    if fmt == "ulog" and "CAL_MAG_COMP_TYP" in params:
        return {0: "off", 1: "throttle", 2: "current", 3: "current"}.get(int(params["CAL_MAG_COMP_TYP"]), "unknown")
    return ""


def _onboard_motor_fit(onboard, on, series, kind, st):
    """The interference of the onboard-corrected field (with offsets and the field strength free)."""
    from ..fit.motor import fit_motor

    u_on = series.at(onboard.t + float(onboard.info.get("t0_s", 0.0)))
    ok = np.isfinite(u_on)
    return fit_motor(on.down[ok], on.mag[ok], u_on[ok], kind, np.zeros(3), np.eye(3), st["field_g"],
                     "offset", None if on.gyro is None else on.gyro[ok], free_field=True)


def _instance_row(path, digest, fmt, inst, onboard, tel, model, notes, clock) -> dict:
    from .. import pipeline, wmm
    from ..fit import CalibrationRefused
    from ..fit.motor import MotorRefused

    row = base_row(path, digest, fmt)
    row["instance"] = inst
    row["vehicle_id"] = tel.vehicle_id
    row["system_id"] = tel.system_id
    row["duration_s"] = onboard.info.get("duration_s")
    row["samples"] = len(onboard)
    row["start_utc"] = tel.utc_start.strftime("%Y-%m-%dT%H:%M:%SZ") if tel.utc_start else None
    row["date"] = tel.utc_start.date().isoformat() if tel.utc_start else None
    checks_ = []          # (name, verdict, sentence)

    def check(name, value, sentence):
        v = grade(name, value)
        row[f"check_{name}"] = v
        if v != "ok":
            w, f, unit, _ = LIMITS[name]
            lim = f if v == "fail" else w
            checks_.append((v, f"{sentence} ({unit} {value:.3g} > {lim:g})"))

    # What the reader had to skip or could not read makes every other number less sure.
    for n in onboard.info.get("notes", []):
        if "truncated" in n or "corrupt" in n:
            checks_.append(("warn", f"the file is damaged: {n}"))
    dur = row["duration_s"] or 0.0
    if len(onboard) < MIN_SAMPLES or dur < MIN_DURATION_S:
        checks_.append(("warn", f"only {len(onboard)} magnetometer samples over {dur:.1f} s: too little to judge "
                                f"the compass (at least {MIN_SAMPLES} samples and {MIN_DURATION_S:g} s)"))
    on = normalise(onboard)
    st = checks.field_stats(on.down, on.mag, on.gyro)
    # A bag, a table or a ULog with only sensor_mag has no autopilot-corrected field: its field is checked after
    # the fresh calibration (the raw field's strength swings with the hard iron; that is not the compass's health).
    has_onboard = fmt in FIXED_AXES and not str(onboard.info.get("topics", {}).get("mag", "")).startswith("sensor_mag")

    pos = tel.position()
    row["lat"], row["lon"], row["alt_m"] = pos if pos else (None, None, None)
    row["gps_source"] = tel.gps["source"] if tel.gps else None
    site = {}           # priors of the fresh calibration, as `calibrate --location` gives them
    f = None
    if pos and tel.utc_start:
        f = wmm.field_at(pos[0], pos[1], pos[2] / 1000.0, tel.utc_start.date())
        # The WMM inclination sets the dip's sign (without it the southern hemisphere's upward field reads as
        # a sign error and the fit is refused) and is a prior on it; the field strength is only compared with,
        # not imposed (a local anomaly must show, not be scaled away).
        site = {"inclination_deg": f.inclination_deg}
        row.update(wmm_field_g=f.intensity_gauss, wmm_inclination_deg=f.inclination_deg,
                   wmm_declination_deg=f.declination_deg, wmm_model=f.model)
        notes += [f"WMM: {w}" for w in f.warnings]
    else:
        notes.append("no GPS fix with a date in the log: the field is not compared with the World Magnetic Model")

    def field_checks(st, which):
        row.update(field_g=st["field_g"], inclination_deg=st["inclination_deg"],
                   onboard_residual_pct=st["residual_pct"], field_change_pct=st["field_change_pct"])
        check("field_change_pct", st["field_change_pct"], f"the {which} field strength changes during the log")
        if f is not None:
            row["field_ratio"] = st["field_g"] / f.intensity_gauss
            row["inclination_diff_deg"] = st["inclination_deg"] - f.inclination_deg
            check("field_ratio", abs(row["field_ratio"] - 1.0),
                  f"the field is {row['field_ratio']:.2f} x the World Magnetic Model's {f.intensity_gauss:.3f} G here")
            check("field_diff_g", abs(st["field_g"] - f.intensity_gauss), "the field strength is off the WMM's")
            check("inclination_deg", abs(row["inclination_diff_deg"]),
                  f"the inclination is {st['inclination_deg']:.1f} deg against the WMM's {f.inclination_deg:.1f} deg")

    if has_onboard:
        field_checks(st, "onboard-corrected")

    row["onboard_motor_comp"] = _onboard_motor(fmt, tel.params)

    t = time.perf_counter()
    raw, why = _raw(path, fmt, inst, onboard)
    if why:
        notes.append(why)
        raw = onboard
    device = onboard.info.get("mag_device_id") or raw.info.get("mag_device_id")
    ofs, ofs_names = _onboard_offset_mg(fmt, tel.params, inst, device)
    if ofs is not None:
        row["onboard_offset_x_mg"], row["onboard_offset_y_mg"], row["onboard_offset_z_mg"] = map(float, ofs)
        row["onboard_offset_mg"] = float(np.linalg.norm(ofs))
        check("offset_mg", row["onboard_offset_mg"], f"the onboard offsets ({ofs_names}) are long")
        check("offset_max_mg", row["onboard_offset_mg"], "the onboard offsets exceed ArduPilot's pre-arm limit")
        notes.append(f"onboard offsets from {ofs_names}")
    elif fmt == "ulog" and device is not None:
        notes.append(f"no onboard offsets: no CAL_MAGn_ID parameter equals the magnetometer's device id {device}")
    rn = normalise(raw)
    clock["read"] += time.perf_counter() - t
    t_cal = time.perf_counter()
    dip = st["inclination_deg"]
    if not site and fmt in FIXED_AXES and np.isfinite(dip) and dip < 0:
        # No GPS, and an upward field: these formats fix their axes, so it is the southern hemisphere, not a
        # sign error (which the fit would refuse it as). The onboard field's dip is the prior then.
        site = {"inclination_deg": dip}
        notes.append(f"no GPS: the field points up ({dip:+.1f} deg in the autopilot's corrected field, whose axes "
                     f"the {fmt} format fixes): southern hemisphere; the fresh calibration takes that dip as its "
                     "inclination")
    # The row takes the calibration and its quality: not the motions still needed or the other segments' fits
    # (a fifth of the CPU per log).
    opts = dict(site, model=model, reference_field_g=row.get("wmm_field_g"), file_parts=False)
    # Motor interference: current where logged, else throttle.
    series = tel.current if tel.current is not None else tel.throttle
    kind = "current" if tel.current is not None else ("throttle" if tel.throttle is not None else None)
    u = None if kind is None else series.at(raw.t + float(raw.info.get("t0_s", 0.0)))
    run = mrun = None
    if kind is not None and raw is not onboard:
        # The interference bends a static fit (a field that moves with the vehicle): a strong one gets it refused
        # or makes it pick the wrong model. Its first estimate on the onboard-corrected field (offsets free, so a
        # stale onboard calibration does not leak into it) is removed before the static fit, and it is then
        # refined jointly with the static parameters on the raw field.
        try:
            k0 = _onboard_motor_fit(onboard, on, series, kind, st).coefficients
            mrun = run = pipeline.calibrate_motor_first(rn, u, kind, k0, source=series, **opts)
        except (CalibrationRefused, MotorRefused) as e:
            notes.append(f"no static and motor fit from the onboard estimate of the interference ({e})")
    if run is None:
        try:
            run = pipeline.calibrate(rn, **opts)
        except CalibrationRefused as e:
            row["cal_refused"] = e.summary + ": " + "; ".join(e.reasons[:2])
            notes.append("no ecompass calibration: " + row["cal_refused"])
        if run is not None and kind is not None:
            try:
                mrun = pipeline.calibrate_motor(run, u, kind, series, **opts)
            except (CalibrationRefused, MotorRefused) as e:
                notes.append(f"no joint motor and static fit ({e}); the interference is fitted on the onboard field")
    if run is not None:
        cal = run.calibration
        q = cal.quality or {}
        row.update(cal_model=cal.model, cal_offset_x_mg=float(cal.offset[0] * 1000),
                   cal_offset_y_mg=float(cal.offset[1] * 1000), cal_offset_z_mg=float(cal.offset[2] * 1000),
                   cal_field_g=float(cal.field_strength), cal_residual_pct=float(cal.residual_pct),
                   cal_heading_error_deg=(q.get("expected_heading_error_deg") or {}).get("tilt30"))
        if ofs is not None and raw is not onboard:
            row["offset_change_mg"] = float(np.linalg.norm(cal.offset * 1000 - ofs))

    corrected = None
    if kind is not None:
        try:
            if mrun is not None:
                mf_d = mrun.calibration.extra["motor"]
                k, s = np.array(mf_d["k_gauss_per_unit"]), np.array(mf_d["k_sigma_gauss_per_unit"])
                corrected = (rn, mrun.calibration, u, k)
                c2 = mrun.calibration
                row.update(cal_model=c2.model, cal_offset_x_mg=float(c2.offset[0] * 1000),
                           cal_offset_y_mg=float(c2.offset[1] * 1000), cal_offset_z_mg=float(c2.offset[2] * 1000),
                           cal_residual_pct=float(c2.residual_pct), cal_with_motor=True)
                if ofs is not None and raw is not onboard:
                    row["offset_change_mg"] = float(np.linalg.norm(c2.offset * 1000 - ofs))
                row.update(motor_interference_pct=mf_d["interference_pct_at_max"],
                           motor_heading_error_deg=mf_d["heading_error_at_hover_deg"], motor_hover=mf_d["u_hover"],
                           motor_max=mf_d["u_max"])
            elif row.get("check_field_change_pct") == "fail":
                # The onboard field itself is not steady (a stale calibration): an interference fitted on it
                # would absorb the calibration error, so none is reported.
                raise MotorRefused("no fresh calibration, and the onboard-corrected field changes too much for "
                                   "the interference to be told from the calibration error")
            else:
                # No fresh calibration: the interference of the onboard-corrected field.
                mf = _onboard_motor_fit(onboard, on, series, kind, st)
                k, s = mf.coefficients, mf.sigma
                row.update(motor_interference_pct=mf.interference_pct(), motor_heading_error_deg=mf.heading_error_deg(),
                           motor_hover=mf.u_hover, motor_max=mf.u_max)
            row["motor_kind"] = kind
            row["motor_source"] = series.source
            for a, v, sv in zip("xyz", k, s):
                row[f"motor_k_{a}_mg"] = float(v * 1000)
                row[f"motor_k_{a}_sigma_mg"] = float(sv * 1000)
            check("interference_pct", row["motor_interference_pct"],
                  f"motor {kind} bends the field ({row['motor_heading_error_deg']:.1f} deg of heading at hover)")
            hover = (f"{row['motor_hover']:.3g} A" if kind == "current" else
                     f"{100 * row['motor_hover']:.0f} % throttle")
            check("motor_heading_deg", row["motor_heading_error_deg"],
                  f"the motor {kind} at hover ({hover}) turns a level heading")
        except MotorRefused as e:
            notes.append(f"no motor-interference fit: {e}")
    else:
        notes.append("no battery current or throttle in the log: no motor-interference fit")

    clock["calibrate"] += time.perf_counter() - t_cal
    # The calibration still holds: onboard heading against the fresh calibration's.
    if run is not None and raw is not onboard and len(raw.t) and len(onboard.t):
        ta = raw.t + float(raw.info.get("t0_s", 0.0))
        tb = onboard.t + float(onboard.info.get("t0_s", 0.0))
        common, ia, ib = np.intersect1d(np.round(ta, 6), np.round(tb, 6), return_indices=True)
        if common.size > 10:
            # The static part only: the interference is graded on its own.
            cal_s = corrected[1] if corrected is not None else run.calibration
            fresh = apply_calibration(rn.mag[ia], cal_s.offset, cal_s.matrix)
            row["onboard_heading_deg"] = checks.heading_difference_rms(on.down[ib], on.mag[ib], fresh)
            check("onboard_heading_deg", row["onboard_heading_deg"],
                  "the onboard calibration's heading differs from a fresh calibration of this log: it no longer holds")

    if run is not None:
        if corrected is not None:
            from ..fit.motor import apply_motor

            cal_m = corrected[1]
            mag_c = apply_motor(rn.mag, np.nan_to_num(corrected[2]), cal_m.offset, cal_m.matrix, corrected[3])
        else:
            mag_c = apply_calibration(rn.mag, run.calibration.offset, run.calibration.matrix)
    if not has_onboard:
        if run is not None:
            field_checks(checks.field_stats(rn.down, mag_c, rn.gyro), "freshly calibrated")
            notes.append("no autopilot-corrected field in the log: the field checks are on the fresh ecompass "
                         "calibration's field")
        else:
            notes.append("no autopilot-corrected field in the log and no fresh calibration: the field strength "
                         "and inclination are not checked")
    # The heading turns as the gyro does.
    if run is not None:
        g = checks.heading_vs_gyro(rn.t, rn.down, mag_c, rn.gyro, rn.conventions.frame)
    else:
        g = checks.heading_vs_gyro(on.t, on.down, on.mag, on.gyro, on.conventions.frame)
    row["gyro_heading_deg"] = g["rms_deg"]
    row["gyro_windows"] = g["windows"]
    if np.isfinite(g["rms_deg"]):
        check("gyro_heading_deg", g["rms_deg"], "the heading does not turn as the gyro does")
    else:
        notes.append(g["reason"])

    order = {"fail": 0, "warn": 1}
    checks_.sort(key=lambda c: order[c[0]])
    row["read_s"], row["calibrate_s"] = clock["read"], clock["calibrate"]
    clock["read"] = clock["calibrate"] = 0.0
    row["verdict"] = worst([c[0] for c in checks_])
    row["reasons"] = [c[1] for c in checks_] or ["all checks within their limits"]
    row["notes"] = notes
    row["error"] = None
    return row
