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
3. ``sensor_mag``: the driver's raw output, *before* PX4's calibration,
   in the sensor (board) frame. The reader rotates it into body FRD the
   way PX4 does: the calibration slot is the ``CAL_MAGn_ID`` equal to the
   sample's ``device_id``; an external magnetometer uses ``CAL_MAGn_ROT``,
   an internal one (``CAL_MAGn_ROT = -1``, or ``is_external`` false) uses
   ``SENS_BOARD_ROT``. The ``CAL_MAGn`` offsets and scales are deliberately
   not applied: ecompass fits its own calibration to the raw field.

``mag_topic`` forces one of these; ``instance`` selects the magnetometer
instance (``multi_id``). The accelerometer and gyro come from
``sensor_combined`` (body frame) when present, else ``sensor_accel`` /
``sensor_gyro`` (``imu_topic="sensor_accel"`` forces that), which are in the
sensor frame and are rotated the same way (``CAL_ACCn_ROT`` /
``CAL_GYROn_ROT`` for an external sensor, else ``SENS_BOARD_ROT``). The
parameters are the log's initial ones; rotations are from
:mod:`ecompass.io.px4_rotation`.
"""
from __future__ import annotations

import contextlib
import io as _io
import os

import numpy as np

from ..errors import UserError
from .align import align, to_recording
from .px4_rotation import FIRST_VERSION_DEPENDENT, rotation_matrix, rotation_name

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
        cut_at = cut_offset(path)
        fh = _SeekGuard(open(path, "rb", buffering=0))
    except OSError as e:
        raise UserError(f"{path}: cannot read ({e.strerror})") from None
    try:
        # pyulog prints corruption notices to stdout; keep them for the notes.
        with contextlib.redirect_stdout(sink):
            ulog = ULog(fh, message_name_filter_list=list(MAG_TOPICS) + ["sensor_accel", "sensor_gyro"],
                        disable_str_exceptions=True)
    except Exception as e:  # pyulog raises plain Exceptions and struct errors for bad files
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UserError(f"{path}: not a readable PX4 ULog file ({msg})") from None
    finally:
        fh.close()
    ulog.ecompass_cut_at = cut_at
    return ulog, sink.getvalue()


#: See :class:`_SeekGuard`: reading more than this many times the file size means pyulog is stuck.
READ_LIMIT_FACTOR = 16


class _SeekGuard(_io.BufferedReader):
    """pyulog's file, which stops a resync loop that makes no progress.

    pyulog seeks back over a corrupt message to resync; near a cut end it can
    seek back further than it read and loop for ever (found by the fuzzer).
    Reading the file :data:`READ_LIMIT_FACTOR` times over is that loop, never
    a real log. Only ``seek`` is Python code: reads stay the C buffered reads
    (a wrapper of every read cost more than pyulog's own parsing), and what
    was read since the last seek is counted at the next seek, where a loop
    must pass.
    """

    def __init__(self, raw):
        super().__init__(raw, buffer_size=1 << 16)
        self.bytes_read = 0
        self._mark = 0
        self._limit = READ_LIMIT_FACTOR * max(os.fstat(raw.fileno()).st_size, 1 << 16)

    def seek(self, offset, whence=0):
        self.bytes_read += max(self.tell() - self._mark, 0)
        if self.bytes_read > self._limit:
            raise ValueError("the reader keeps re-reading the same damaged part of the file and makes no progress")
        self._mark = super().seek(offset, whence)
        return self._mark


#: ULog file header: magic, version, start timestamp (bytes).
_FILE_HEADER = 16


def cut_offset(path: str) -> int | None:
    """Byte offset of a message the file ends inside (a log cut short), or None when the last message is whole.

    pyulog stops silently at such a message. Every ULog message after the
    16-byte file header is framed as ``uint16 size, uint8 type, payload``,
    so walking the sizes from the header to the end says whether the file
    ends on a message boundary.

    Parameters
    ----------
    path : str
        ``.ulg`` file.
    """
    with open(path, "rb") as f:
        buf = f.read()
    size = len(buf)
    pos = _FILE_HEADER
    if size <= pos:
        return None
    while pos + 3 <= size:
        nxt = pos + 3 + (buf[pos] | (buf[pos + 1] << 8))
        if nxt > size:
            return pos
        pos = nxt
    return None if pos == size else pos


def _datasets(ulog) -> dict:
    """``{(name, multi_id): data dict}`` for the topics that hold samples."""
    return {(d.name, d.multi_id): d.data for d in ulog.data_list if len(d.data.get("timestamp", [])) > 0}


#: PX4 calibration parameter stems: sensor_mag -> CAL_MAGn_*, sensor_accel -> CAL_ACCn_*, ...
CAL_KIND = {"sensor_mag": "MAG", "sensor_accel": "ACC", "sensor_gyro": "GYRO"}


def _device_id(d: dict) -> tuple[int | None, str]:
    """The one ``device_id`` of a raw sensor topic, or None with the reason."""
    if "device_id" not in d:
        return None, "the topic has no device_id field"
    ids = np.unique(np.asarray(d["device_id"], np.int64))
    ids = ids[ids != 0]
    if len(ids) != 1:
        return None, (f"it logs {len(ids)} different device ids" if len(ids) else "its device_id is 0")
    return int(ids[0]), ""


def _sensor_to_body(topic: str, mid: int, d: dict, params: dict, changed: set) -> tuple[np.ndarray | None, str]:
    """How PX4 rotates a raw ``sensor_mag`` / ``sensor_accel`` / ``sensor_gyro`` reading into body FRD.

    Parameters
    ----------
    topic : str
        ``sensor_mag``, ``sensor_accel`` or ``sensor_gyro``.
    mid : int
        The topic instance (``multi_id``), for the note.
    d : dict
        The topic's data (``device_id`` and, for ``sensor_mag``, optionally ``is_external``).
    params : dict
        The ULog's initial parameters.
    changed : set of str
        Names of parameters changed during the log.

    Returns
    -------
    (numpy.ndarray or None, str)
        ``R`` (dimensionless, ``v_body = R @ v_sensor``) and the note saying
        what was applied; ``R`` is None when the rotation cannot be determined.
    """
    kind = CAL_KIND[topic]
    what = f"{topic}[{mid}]"
    dev, why = _device_id(d)
    if dev is None:
        return None, f"{what}: rotation unknown ({why})"
    what = f"{what} device {dev}"
    # PX4 stores the uint32 device id in an int32 parameter: compare modulo 2^32.
    slots = sorted(int(k[len(f"CAL_{kind}"):-len("_ID")]) for k, v in params.items()
                   if k.startswith(f"CAL_{kind}") and k.endswith("_ID")
                   and k[len(f"CAL_{kind}"):-len("_ID")].isdigit() and (int(v) & 0xFFFFFFFF) == dev)
    slot = slots[0] if slots else None
    cal_rot_name = None if slot is None else f"CAL_{kind}{slot}_ROT"
    cal_rot = None if slot is None else params.get(cal_rot_name)
    external = None
    if "is_external" in d and len(d["is_external"]):
        external = bool(np.asarray(d["is_external"])[0])
    elif cal_rot is not None:
        external = int(cal_rot) >= 0        # PX4 keeps CAL_xn_ROT = -1 for internal sensors
    elif topic != "sensor_mag" or slot is not None:
        # IMUs are almost always on the board; a matched magnetometer slot without a
        # ROT parameter is an older PX4's internal one.
        external = False
    if external is None:
        return None, (f"{what}: rotation unknown (no CAL_{kind}n_ID parameter equals the device id, so "
                      f"neither CAL_{kind}n_ROT nor SENS_BOARD_ROT can be chosen)")
    if external:
        if cal_rot is None:
            return None, (f"{what}: rotation unknown (an external sensor, but no CAL_{kind}n_ROT for it"
                          f"{'' if slot is None else f': CAL_{kind}{slot}_ID matches and {cal_rot_name} is absent'})")
        used, value, how = cal_rot_name, int(cal_rot), "external"
    else:
        if "SENS_BOARD_ROT" not in params:
            return None, f"{what}: rotation unknown (an internal sensor, but the log has no SENS_BOARD_ROT)"
        used, value = "SENS_BOARD_ROT", int(params["SENS_BOARD_ROT"])
        how = "internal" + (f": {cal_rot_name} = {int(cal_rot)}" if cal_rot is not None else
                            ": sensor_mag.is_external is false" if "is_external" in d else
                            f", assumed: no CAL_{kind}n_ROT for it" if slot is not None else
                            f", assumed: no CAL_{kind}n_ID equals the device id")
    try:
        rot = rotation_matrix(value)
    except KeyError:
        return None, f"{what}: rotation unknown ({used} = {value} is not a PX4 rotation this reader knows)"
    note = f"{what}: rotated into body FRD by {used} = {value} ({rotation_name(value)}; {how})"
    if value >= FIRST_VERSION_DEPENDENT:
        note += ("; PX4 releases before about v1.12 numbered rotations from 26 on differently: if the axes "
                 "look wrong, override with --mag-axes / --accel-axes")
    if used in changed:
        note += f"; {used} changed during the log, its initial value is used"
    return rot, note


def _rotate(v: np.ndarray | None, rot: np.ndarray | None) -> np.ndarray | None:
    """``v_body = R @ v_sensor`` for every row; unchanged when either is None."""
    return v if v is None or rot is None else v @ rot.T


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
    params = dict(ulog.initial_parameters)
    changed = {name for _, name, _ in getattr(ulog, "changed_parameters", [])}
    mag_rot = acc_rot = None        # sensor-to-body rotations applied to raw topics
    names = sorted({n for n, _ in data})
    notes = []
    if ulog.file_corruption or "corruption" in printed.lower():
        notes.append("pyulog reported corrupt data in the file; the samples it could decode are used")
    warnings = []
    if ulog.ecompass_cut_at is not None and not ulog.file_corruption:
        # (On a corrupt log pyulog resyncs, so the sizes need not frame the file: the note above says it.)
        warnings.append(f"the log ends early: it is cut in the middle of a message at byte {ulog.ecompass_cut_at} "
                        "(truncated file); only the samples before the cut are used")
        notes.append(warnings[-1])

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
    mag_device, _ = _device_id(d)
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
        notes.append(f"magnetometer: vehicle_magnetometer instance {mid} (body frame, already calibrated by "
                     "PX4: CAL_MAG* offsets, scales and rotation applied onboard; --mag-topic sensor_mag reads "
                     "the raw field)")
    else:
        t_mag = _sample_time_us(d) * 1e-6
        mag = _vec(d, ["x", "y", "z"])
        notes.append(f"magnetometer: sensor_mag instance {mid} (PX4's raw reading, before its CAL_MAG* "
                     "calibration, in the sensor frame; the offsets and scales are not applied)")
        mag_rot, note = _sensor_to_body("sensor_mag", mid, d, params, changed)
        mag = _rotate(mag, mag_rot)
        notes.append(note if mag_rot is not None else
                     note + "; the magnetometer stays in its sensor axes: give --mag-axes to map them onto the body")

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
        notes.append(f"accelerometer: sensor_accel instance {aid} (PX4's raw reading, in the sensor frame)")
        acc_rot, note = _sensor_to_body("sensor_accel", aid, ds, params, changed)
        acc = _rotate(acc, acc_rot)
        notes.append(note if acc_rot is not None else
                     note + "; the accelerometer stays in its sensor axes: give --accel-axes to map them onto the body")
        gyro = None
        gs = data.get(("sensor_gyro", aid))
        if gs is not None and _vec(gs, ["x", "y", "z"]) is not None:
            # Put the gyro on the accelerometer times first; align then interpolates both.
            tg = _sample_time_us(gs) * 1e-6
            g = _vec(gs, ["x", "y", "z"])
            gyro_rot, note = _sensor_to_body("sensor_gyro", aid, gs, params, changed)
            g = _rotate(g, gyro_rot)
            o = np.argsort(tg, kind="stable")
            gyro = np.column_stack([np.interp(t_imu, tg[o], g[o, j], left=np.nan, right=np.nan) for j in range(3)])
            notes.append("gyro: sensor_gyro; " + note
                         + ("" if gyro_rot is not None else "; the gyro stays in its sensor axes"))
    # Both streams must be on the same axes for tilt compensation.
    mag_body = src != "sensor_mag" or mag_rot is not None
    acc_body = imu_src == "sensor_combined" or acc_rot is not None
    if mag_body != acc_body:
        notes.append(f"the {'magnetometer' if mag_body else 'accelerometer'} is in body axes but the "
                     f"{'accelerometer' if mag_body else 'magnetometer'} is not: give "
                     f"{'--accel-axes' if mag_body else '--mag-axes'} to put it on the body axes")

    al = align(t_mag, mag, t_imu, acc, gyro)
    info = {"format_detail": "PX4 ULog", "topics": {"mag": f"{src}[{mid}]", "accel": imu_src},
            "mag_device_id": mag_device, "notes": notes, "warnings": warnings}
    return to_recording(path, "ulog", al, CONVENTIONS, info)
