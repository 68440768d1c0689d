"""Synthetic flight logs with a known truth: ULog and DataFlash, for the motor and fleet tests and the bench.

Each :class:`LogSpec` describes a flight: where and when (the field is the World
Magnetic Model's there, optionally scaled by a local anomaly), the vehicle's
hard and soft iron, the onboard calibration the autopilot had (right or stale),
the motor interference per amp, which topics are logged, and how the file is
broken, if it is. :func:`write_log` writes it with the same writers the reader
tests use (``tests/ulog_writer.py``, ``tests/dataflash_writer.py``).

Frames: body FRD, NED reference; the raw field is ``A h + b + k u`` (Gauss)
with ``h`` the field in body axes and ``u`` the battery current (A).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime, timezone

import numpy as np
from scipy.spatial.transform import Rotation

from dataflash_writer import IMU, MAG, PARM, DataFlashWriter
from ulog_writer import write_ulog

G = 9.80665
MAG_DEV = 396809
ACC_DEV = 1310988
GYR_DEV = 1310989
GPS = ("GPS", "QBBIHBcLLeffffB", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U")
BAT = ("BAT", "QBfffffcf", "TimeUS,Inst,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res")
CTUN = ("CTUN", "Qfff", "TimeUS,ThI,ABst,ThO")
#: Throttle that goes with a current, for the logs (a simple linear motor model).
AMPS_AT_FULL_THROTTLE = 40.0
XYZ = [("uint64_t", "timestamp"), ("uint32_t", "device_id"), ("float", "x"), ("float", "y"), ("float", "z")]
VMAG = [("uint64_t", "timestamp"), ("uint32_t", "device_id"), ("float", "magnetometer_ga[0]"),
        ("float", "magnetometer_ga[1]"), ("float", "magnetometer_ga[2]")]
BATT = [("uint64_t", "timestamp"), ("float", "voltage_v"), ("float", "current_a")]
ACT = [("uint64_t", "timestamp")] + [("float", f"control[{i}]") for i in range(4)]
VGPS = [("uint64_t", "timestamp"), ("uint64_t", "time_utc_usec"), ("int32_t", "lat"), ("int32_t", "lon"),
        ("int32_t", "alt"), ("uint8_t", "fix_type")]


@dataclass
class LogSpec:
    """One synthetic flight and how it is written.

    Attributes
    ----------
    name : str
        File stem.
    fmt : {"ulog", "dataflash"}
    vehicle : str
        Vehicle identity (ULog ``sys_uuid``; DataFlash ``BRD_SERIAL_NUM``, a number).
    system_id : int
    lat, lon, alt_m : float
        Position (deg, deg, m).
    when : datetime
        UTC time of the first GPS fix.
    offset : numpy.ndarray
        True hard iron, Gauss, body axes.
    soft : numpy.ndarray
        True soft iron ``A`` (symmetric), dimensionless.
    k : numpy.ndarray
        True motor interference, Gauss per amp, body axes.
    onboard_offset, onboard_soft : numpy.ndarray
        What the autopilot's calibration assumes (equal to the truth when it still holds).
    field_scale : float
        Local field / WMM field (1: no anomaly).
    gps, battery, throttle : bool
        Whether those topics are logged.
    broken : str or None
        ``"truncated"``, ``"garbage"``, ``"empty"`` or ``"header"``: the file is written and then broken.
    n : int
        Magnetometer samples (20 Hz).
    seed : int
    """

    name: str
    fmt: str
    vehicle: str
    system_id: int
    lat: float
    lon: float
    alt_m: float
    when: datetime
    offset: np.ndarray
    soft: np.ndarray
    k: np.ndarray
    onboard_offset: np.ndarray
    onboard_soft: np.ndarray
    field_scale: float = 1.0
    gps: bool = True
    battery: bool = True
    throttle: bool = True
    broken: str | None = None
    n: int = 400
    seed: int = 0
    expect: dict = field(default_factory=dict)


def field_ned(spec: LogSpec) -> np.ndarray:
    """The true field in NED, Gauss (WMM at the place and date, times ``field_scale``)."""
    from ecompass import wmm

    f = wmm.field_at(spec.lat, spec.lon, spec.alt_m / 1000.0, spec.when.date())
    return spec.field_scale * np.array([f.north_gauss, f.east_gauss, f.vertical_gauss])


def flight(spec: LogSpec):
    """Times (s), attitudes, body rates (rad/s), current (A) and the raw and true body field (Gauss)."""
    rng = np.random.default_rng(spec.seed)
    n = spec.n
    t = np.arange(n) / 20.0
    s = np.linspace(0, 1, n)
    yaw = 360.0 * 2.0 * s + rng.uniform(0, 360)
    roll = 35.0 * np.sin(2 * np.pi * (3.0 * s + rng.uniform()))
    pitch = 30.0 * np.sin(2 * np.pi * (2.0 * s + rng.uniform()))
    rot = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]), degrees=True)
    dt = np.diff(t)
    w = (rot[:-1].inv() * rot[1:]).as_rotvec() / dt[:, None]
    w = np.vstack([w, w[-1:]])
    u = 4.0 + 24.0 * (0.5 + 0.5 * np.sin(2 * np.pi * (5.3 * s + rng.uniform()))) + rng.normal(0, 0.3, n)
    u = np.clip(u, 0.0, None)
    h = rot.inv().apply(field_ned(spec))
    raw = h @ np.asarray(spec.soft).T + spec.offset + np.outer(u, spec.k) + rng.normal(0, 0.0015, (n, 3))
    down = rot.inv().apply([0.0, 0.0, 1.0])
    acc = -G * down + rng.normal(0, 0.02, (n, 3))
    return t, rot, w, u, raw, h, acc


def _us(t):
    return (1_000_000 + np.round(np.asarray(t) * 1e6)).astype(np.int64)


def write_log(spec: LogSpec, folder) -> str:
    """Write ``spec`` into ``folder`` and return the path."""
    ext = ".ulg" if spec.fmt == "ulog" else ".bin"
    path = folder / (spec.name + ext)
    t, rot, w, u, raw, h, acc = flight(spec)
    if spec.fmt == "ulog":
        _ulog(spec, path, t, w, u, raw, acc)
    else:
        _dataflash(spec, path, t, w, u, raw, acc)
    if spec.broken:
        data = path.read_bytes()
        cut = {"truncated": data[: len(data) // 3], "header": data[:16], "empty": b"",
               "garbage": bytes(np.random.default_rng(spec.seed).integers(0, 256, 4000, dtype=np.uint8))}
        path.write_bytes(cut[spec.broken])
    return str(path)


def _imu_times(t):
    dt = t[1] - t[0]
    return np.r_[t[0] - dt / 2, t, t[-1] + dt / 2]


def _pad(v):
    return np.vstack([v[:1], v, v[-1:]])


def _ulog(spec, path, t, w, u, raw, acc):
    us = _us(t)
    ti = _us(_imu_times(t))
    s = np.asarray(spec.onboard_soft)
    off = np.asarray(spec.onboard_offset)
    comp = np.zeros(3)          # onboard power compensation off
    onboard = (raw - off) @ s.T
    topics = [
        ("sensor_accel", 0, XYZ, [(int(a), ACC_DEV, *map(float, v)) for a, v in zip(ti, _pad(acc))]),
        ("sensor_gyro", 0, XYZ, [(int(a), GYR_DEV, *map(float, v)) for a, v in zip(ti, _pad(w))]),
        ("sensor_mag", 0, XYZ, [(int(a), MAG_DEV, *map(float, v)) for a, v in zip(us, raw)]),
        ("vehicle_magnetometer", 0, VMAG, [(int(a), MAG_DEV, *map(float, v)) for a, v in zip(us, onboard)]),
    ]
    if spec.battery:
        topics.append(("battery_status", 0, BATT, [(int(a), 15.8, float(c)) for a, c in zip(us[::2], u[::2])]))
    if spec.throttle:
        thr = np.clip(u / AMPS_AT_FULL_THROTTLE, 0, 1)
        topics.append(("actuator_controls_0", 0, ACT, [(int(a), 0.0, 0.0, 0.0, float(c))
                                                        for a, c in zip(us[::2], thr[::2])]))
    if spec.gps:
        utc0 = int(spec.when.timestamp() * 1e6)
        topics.append(("vehicle_gps_position", 0, VGPS,
                       [(int(a), utc0 + int(a - us[0]), int(round(spec.lat * 1e7)), int(round(spec.lon * 1e7)),
                         int(round(spec.alt_m * 1000)), 3) for a in us[::20]]))
    params = {"CAL_MAG0_ID": MAG_DEV, "CAL_MAG0_ROT": -1, "SENS_BOARD_ROT": 0, "MAV_SYS_ID": int(spec.system_id),
              "CAL_MAG_COMP_TYP": 0}
    for name, v in zip(("XOFF", "YOFF", "ZOFF"), off):
        params["CAL_MAG0_" + name] = float(v)
    for name, v in zip(("XSCALE", "YSCALE", "ZSCALE"), np.diag(s)):
        params["CAL_MAG0_" + name] = float(v)
    for name, v in zip(("XODIAG", "YODIAG", "ZODIAG"), (s[0, 1], s[0, 2], s[1, 2])):
        params["CAL_MAG0_" + name] = float(v)
    for name, v in zip(("XCOMP", "YCOMP", "ZCOMP"), comp):
        params["CAL_MAG0_" + name] = float(v)
    write_ulog(path, topics, params, info={"sys_uuid": spec.vehicle})


def _dataflash(spec, path, t, w, u, raw, acc):
    us = _us(t)
    ti = _us(_imu_times(t))
    wr = DataFlashWriter()
    for d in (MAG, IMU, PARM, GPS, BAT, CTUN):
        wr.define(*d)
    d_mat = np.asarray(spec.onboard_soft)
    ofs_mg = -np.asarray(spec.onboard_offset) * 1000.0          # ArduPilot adds its offsets
    params = {"SYSID_THISMAV": spec.system_id, "BRD_SERIAL_NUM": int(spec.vehicle), "COMPASS_MOTCT": 0}
    for a, v in zip("XYZ", ofs_mg):
        params[f"COMPASS_OFS_{a}"] = float(v)
    for a, v in zip("XYZ", np.diag(d_mat)):
        params[f"COMPASS_DIA_{a}"] = float(v)
    for a, v in zip("XYZ", (d_mat[0, 1], d_mat[0, 2], d_mat[1, 2])):
        params[f"COMPASS_ODI_{a}"] = float(v)
    for k, v in params.items():
        wr.write("PARM", 0, k, float(v), float(v))
    stored = (raw * 1000.0 + ofs_mg) @ d_mat.T          # no onboard motor compensation (COMPASS_MOTCT 0)
    events = []
    for a, v in zip(ti, _pad(acc)):
        events.append((int(a), 0, ("IMU", int(a), 0, 0.0, 0.0, 0.0, *map(float, v), 0, 0, 25.0, 1, 1, 400, 400)))
    wi = dict(zip(ti.tolist(), _pad(w).tolist()))
    events = [(a, o, (m[0], m[1], m[2], *wi[a], *m[6:])) for a, o, m in events]
    for a, m in zip(us, stored):
        mi = [int(round(x)) for x in m]
        events.append((int(a), 1, ("MAG", int(a), 0, *mi, *[int(round(x)) for x in ofs_mg], 0, 0, 0, 1, 0)))
    if spec.battery:
        for a, c in zip(us[::2], u[::2]):
            events.append((int(a), 2, ("BAT", int(a), 0, 15.8, 15.9, float(c), 0.0, 0.0, 25.0, 0.01)))
    if spec.throttle:
        thr = np.clip(u / AMPS_AT_FULL_THROTTLE, 0, 1)
        for a, c in zip(us[::2], thr[::2]):
            events.append((int(a), 3, ("CTUN", int(a), float(c), 0.0, float(c))))
    if spec.gps:
        gps_s = (spec.when - datetime(1980, 1, 6, tzinfo=timezone.utc)).total_seconds() + 18
        for a in us[::20]:
            tt = gps_s + (a - us[0]) * 1e-6
            wk, ms = int(tt // (7 * 86400)), int(round((tt % (7 * 86400)) * 1000))
            events.append((int(a), 4, ("GPS", int(a), 0, 3, ms, wk, 12, 0.8, spec.lat, spec.lon, spec.alt_m,
                                       0.0, 0.0, 0.0, 0.0, 0)))
    for _, _, m in sorted(events, key=lambda e: (e[0], e[1])):
        wr.write(*m)
    wr.save(path)
