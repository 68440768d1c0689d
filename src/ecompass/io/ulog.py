"""PX4 ULog (``.ulg``) via ``pyulog``.

PX4's conventions: body FRD (x forward, y right, z down), accelerometer as
specific force in m/s^2 (a level vehicle reads -9.81 on z), magnetometer in
Gauss, gyro in rad/s.

Where the magnetometer comes from, in order of preference:

1. ``sensor_combined.magnetometer_ga`` (older PX4): body frame, with PX4's
   calibration (``CAL_MAG*``) already applied; a new sample is a new
   ``timestamp + magnetometer_timestamp_relative``.
2. ``vehicle_magnetometer`` (newer PX4): body frame, calibrated, one
   instance per magnetometer.
3. ``sensor_mag``: the driver's uncalibrated output, in the sensor frame
   (``CAL_MAG{n}_ROT`` and ``SENS_BOARD_ROT`` not yet applied).

``mag_topic`` forces one of these; ``instance`` selects the magnetometer
instance (``multi_id``). The accelerometer and gyro come from
``sensor_combined`` (body frame) when present, else ``sensor_accel`` /
``sensor_gyro`` (``imu_topic="sensor_accel"`` forces that).
"""
from __future__ import annotations

import contextlib
import io as _io

import numpy as np

from ..errors import UserError
from .align import align, to_recording

CONVENTIONS = {"accel_convention": "specific-force", "accel_units": "m/s2", "mag_units": "gauss",
               "frame": "z-down", "accel_axes": "x,y,z", "mag_axes": "x,y,z"}
MAG_TOPICS = ("sensor_combined", "vehicle_magnetometer", "sensor_mag")
IMU_TOPICS = ("sensor_combined", "sensor_accel")
#: PX4 marks a missing relative timestamp with this value.
RELATIVE_TIMESTAMP_INVALID = 0x7FFFFFFF


def _vec(d: dict, names) -> np.ndarray | None:
    """Stack three fields, or None when any is missing."""
    if not all(n in d for n in names):
        return None
    return np.column_stack([np.asarray(d[n], float) for n in names])


def _array3(d: dict, base: str) -> np.ndarray | None:
    return _vec(d, [f"{base}[{i}]" for i in range(3)])


def _sample_time_us(d: dict) -> np.ndarray:
    """Sample time of a topic: ``timestamp_sample`` where logged (newer PX4), else ``timestamp``."""
    key = "timestamp_sample" if "timestamp_sample" in d else "timestamp"
    return np.asarray(d[key], dtype=np.int64)


def _open(path: str):
    try:
        from pyulog import ULog
    except ImportError:
        raise UserError(f"{path}: reading PX4 ULog needs pyulog; pip install 'ecompass[px4]'") from None
    sink = _io.StringIO()
    try:
        # pyulog prints corruption notices to stdout; keep them for the notes.
        with contextlib.redirect_stdout(sink):
            ulog = ULog(path, message_name_filter_list=list(MAG_TOPICS) + ["sensor_accel", "sensor_gyro"],
                        disable_str_exceptions=True)
    except Exception as e:  # pyulog raises plain Exceptions and struct errors for bad files
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UserError(f"{path}: not a readable PX4 ULog file ({msg})") from None
    return ulog, sink.getvalue()


def _datasets(ulog) -> dict:
    """``{(name, multi_id): data dict}`` for the topics that hold samples."""
    return {(d.name, d.multi_id): d.data for d in ulog.data_list if len(d.data.get("timestamp", [])) > 0}


def read_ulog(path: str, instance: int | None = None, mag_topic: str | None = None,
              imu_topic: str | None = None, **_ignored):
    """Read a PX4 ULog.

    Parameters
    ----------
    path : str
        ``.ulg`` file.
    instance : int, optional
        Magnetometer instance (``multi_id``) for logs with several.
    mag_topic : {"sensor_combined", "vehicle_magnetometer", "sensor_mag"}, optional
        Force the magnetometer topic (default: the first present, in that order).
    imu_topic : {"sensor_combined", "sensor_accel"}, optional
        Force the accelerometer topic.

    Returns
    -------
    Recording
        One row per new magnetometer sample; accelerometer in m/s^2,
        magnetometer in Gauss, gyro in rad/s.
    """
    ulog, printed = _open(path)
    data = _datasets(ulog)
    names = sorted({n for n, _ in data})
    notes = []
    if ulog.file_corruption or "corruption" in printed.lower():
        notes.append("pyulog reported corrupt data in the file; the samples it could decode are used")

    for opt, val, allowed in (("--mag-topic", mag_topic, MAG_TOPICS), ("--imu-topic", imu_topic, IMU_TOPICS)):
        if val is not None and val.lstrip("/") not in allowed:
            raise UserError(f"{path}: {opt} {val!r}: a ULog offers {', '.join(allowed)}")
    mag_topic = mag_topic.lstrip("/") if mag_topic else None
    imu_topic = imu_topic.lstrip("/") if imu_topic else None

    def has_mag(name, mid):
        d = data.get((name, mid))
        if d is None:
            return False
        if name == "sensor_combined":
            return _array3(d, "magnetometer_ga") is not None
        if name == "vehicle_magnetometer":
            return _array3(d, "magnetometer_ga") is not None
        return _vec(d, ["x", "y", "z"]) is not None

    mid = 0 if instance is None else int(instance)
    candidates = [mag_topic] if mag_topic else list(MAG_TOPICS)
    src = next((n for n in candidates if has_mag(n, mid)), None)
    if src is None:
        have = {n: sorted(m for nn, m in data if nn == n) for n in MAG_TOPICS if any(nn == n for nn, _ in data)}
        if not data:
            raise UserError(f"{path}: the ULog holds no sensor data (truncated or empty log?); "
                            "give a complete .ulg file")
        if instance is not None and have:
            listing = "; ".join(f"{n} instances {', '.join(map(str, v))}" for n, v in have.items())
            raise UserError(f"{path}: no magnetometer instance {instance} ({listing}); pass one of those with --instance")
        raise UserError(f"{path}: no magnetometer in the ULog (topics with data: {', '.join(names) or 'none'}); "
                        "log sensor_combined, vehicle_magnetometer or sensor_mag")
    d = data[(src, mid)]
    if src in ("sensor_combined",):
        t_us = np.asarray(d["timestamp"], np.int64)
        rel = np.asarray(d["magnetometer_timestamp_relative"], np.int64) \
            if "magnetometer_timestamp_relative" in d else np.zeros_like(t_us)
        m = _array3(d, "magnetometer_ga")
        valid = rel != RELATIVE_TIMESTAMP_INVALID
        tm_us = t_us + rel
        # sensor_combined repeats the last magnetometer sample in every IMU row:
        # a new sample is a new magnetometer timestamp.
        new = valid & np.r_[True, np.diff(tm_us) != 0]
        repeats = int(valid.sum() - new.sum())
        t_mag, mag = tm_us[new] * 1e-6, m[new]
        notes.append(f"magnetometer: sensor_combined.magnetometer_ga, {new.sum()} new samples "
                     f"(by magnetometer_timestamp_relative) out of {len(t_us)} rows ({repeats} rows repeat "
                     "the previous sample)")
        notes.append("PX4 already applied its magnetometer calibration (CAL_MAG*) and board rotation")
    elif src == "vehicle_magnetometer":
        t_mag = _sample_time_us(d) * 1e-6
        mag = _array3(d, "magnetometer_ga")
        notes.append(f"magnetometer: vehicle_magnetometer instance {mid} (body frame, PX4's calibration applied)")
    else:
        t_mag = _sample_time_us(d) * 1e-6
        mag = _vec(d, ["x", "y", "z"])
        rot = {k: v for k, v in ulog.initial_parameters.items()
               if k in (f"CAL_MAG{mid}_ROT", "SENS_BOARD_ROT") and v not in (0, -1)}
        notes.append(f"magnetometer: sensor_mag instance {mid} (the driver's uncalibrated output, sensor frame)")
        if rot:
            notes.append("PX4 rotates this magnetometer into the body frame later ("
                         + ", ".join(f"{k}={v}" for k, v in rot.items())
                         + "); pass --mag-axes (and --accel-axes) for that rotation")

    # IMU
    imu_src = imu_topic
    if imu_src is None:
        imu_src = "sensor_combined" if ("sensor_combined", 0) in data else "sensor_accel"
    if imu_src == "sensor_combined":
        ds = data.get(("sensor_combined", 0))
        acc = None if ds is None else _array3(ds, "accelerometer_m_s2")
        if acc is None:
            raise UserError(f"{path}: sensor_combined has no accelerometer_m_s2 field; pass --imu-topic sensor_accel")
        t0 = np.asarray(ds["timestamp"], np.int64)
        arel = np.asarray(ds.get("accelerometer_timestamp_relative", np.zeros_like(t0)), np.int64)
        arel = np.where(arel == RELATIVE_TIMESTAMP_INVALID, 0, arel)
        t_imu = (t0 + arel) * 1e-6
        gyro = _array3(ds, "gyro_rad")
        notes.append("accelerometer and gyro: sensor_combined (body frame; gyro taken at the accelerometer times)")
    else:
        aid = mid if ("sensor_accel", mid) in data else 0
        ds = data.get(("sensor_accel", aid))
        acc = None if ds is None else _vec(ds, ["x", "y", "z"])
        if acc is None:
            raise UserError(f"{path}: no accelerometer in the ULog (topics with data: {', '.join(names)}); "
                            "log sensor_combined or sensor_accel")
        t_imu = _sample_time_us(ds) * 1e-6
        gyro = None
        gs = data.get(("sensor_gyro", aid))
        if gs is not None and _vec(gs, ["x", "y", "z"]) is not None:
            # Put the gyro on the accelerometer times first; align then interpolates both.
            tg = _sample_time_us(gs) * 1e-6
            g = _vec(gs, ["x", "y", "z"])
            o = np.argsort(tg, kind="stable")
            gyro = np.column_stack([np.interp(t_imu, tg[o], g[o, j], left=np.nan, right=np.nan) for j in range(3)])
        notes.append(f"accelerometer: sensor_accel instance {aid} (sensor frame)"
                     + ("; gyro: sensor_gyro" if gyro is not None else ""))

    al = align(t_mag, mag, t_imu, acc, gyro)
    info = {"format_detail": "PX4 ULog", "topics": {"mag": f"{src}[{mid}]", "accel": imu_src},
            "notes": notes}
    return to_recording(path, "ulog", al, CONVENTIONS, info)
