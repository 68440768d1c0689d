"""Synthetic flight logs with a known truth: ULog, DataFlash and ROS bags, for the motor and fleet tests and the bench.

Each :class:`LogSpec` describes a flight: where and when (the field is the World
Magnetic Model's there, optionally scaled by a local anomaly), the vehicle's
hard and soft iron, the onboard calibration the autopilot had (right or stale),
the motor interference per amp, which topics are logged, and how the file is
broken, if it is. :func:`write_log` writes it with the same writers the reader
tests use (``tests/ulog_writer.py``, ``tests/dataflash_writer.py``, and rosbags' rosbag2
writer as ``tests/test_io_rosbag.py`` uses it).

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
    fmt : {"ulog", "dataflash", "rosbag"}
        ``rosbag``: a rosbag2 folder (MCAP storage) with ``sensor_msgs`` Imu, MagneticField,
        NavSatFix and BatteryState in ROS axes (FLU, the body FRD turned about x).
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
        Magnetometer samples.
    rate_hz : float
        Their rate, Hz (the flight's turns are slow enough to be quasi-static at 10 Hz and 30 s).
    seed : int
    cal_slot : int
        ULog: the ``CAL_MAGn`` slot of the magnetometer's calibration (``CAL_MAGn_ID`` = its device id);
        the slots before it belong to another device and hold other offsets.
    battery_instance : int
        The battery whose current is logged (ULog ``battery_status`` instance, DataFlash ``BAT`` ``Inst``).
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
    rate_hz: float = 10.0
    seed: int = 0
    expect: dict = field(default_factory=dict)
    cal_slot: int = 0
    battery_instance: int = 0


def field_ned(spec: LogSpec) -> np.ndarray:
    """The true field in NED, Gauss (WMM at the place and date, times ``field_scale``)."""
    from ecompass import wmm

    f = wmm.field_at(spec.lat, spec.lon, spec.alt_m / 1000.0, spec.when.date())
    return spec.field_scale * np.array([f.north_gauss, f.east_gauss, f.vertical_gauss])


def flight(spec: LogSpec):
    """Times (s), attitudes, body rates (rad/s), current (A) and the raw and true body field (Gauss)."""
    rng = np.random.default_rng(spec.seed)
    n = spec.n
    t = np.arange(n) / spec.rate_hz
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
    ext = {"ulog": ".ulg", "dataflash": ".bin", "rosbag": ""}[spec.fmt]
    path = folder / (spec.name + ext)
    t, rot, w, u, raw, h, acc = flight(spec)
    if spec.fmt == "rosbag":
        return _rosbag(spec, path, t, w, u, raw, acc)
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
        topics.append(("battery_status", spec.battery_instance, BATT,
                       [(int(a), 15.8, float(c)) for a, c in zip(us[::2], u[::2])]))
    if spec.throttle:
        thr = np.clip(u / AMPS_AT_FULL_THROTTLE, 0, 1)
        topics.append(("actuator_controls_0", 0, ACT, [(int(a), 0.0, 0.0, 0.0, float(c))
                                                        for a, c in zip(us[::2], thr[::2])]))
    if spec.gps:
        utc0 = int(spec.when.timestamp() * 1e6)
        topics.append(("vehicle_gps_position", 0, VGPS,
                       [(int(a), utc0 + int(a - us[0]), int(round(spec.lat * 1e7)), int(round(spec.lon * 1e7)),
                         int(round(spec.alt_m * 1000)), 3) for a in us[::20]]))
    params = {"SENS_BOARD_ROT": 0, "MAV_SYS_ID": int(spec.system_id), "CAL_MAG_COMP_TYP": 0}
    for slot in range(spec.cal_slot):            # another magnetometer's calibration (not logged)
        params.update({f"CAL_MAG{slot}_ID": MAG_DEV + 256 * (slot + 1), f"CAL_MAG{slot}_ROT": 0,
                       **{f"CAL_MAG{slot}_{a}OFF": 0.3 + 0.1 * j for j, a in enumerate("XYZ")}})
    c = f"CAL_MAG{spec.cal_slot}_"
    params.update({c + "ID": MAG_DEV, c + "ROT": -1})
    for name, v in zip(("XOFF", "YOFF", "ZOFF"), off):
        params[c + name] = float(v)
    for name, v in zip(("XSCALE", "YSCALE", "ZSCALE"), np.diag(s)):
        params[c + name] = float(v)
    for name, v in zip(("XODIAG", "YODIAG", "ZODIAG"), (s[0, 1], s[0, 2], s[1, 2])):
        params[c + name] = float(v)
    for name, v in zip(("XCOMP", "YCOMP", "ZCOMP"), comp):
        params[c + name] = float(v)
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
            events.append((int(a), 2, ("BAT", int(a), spec.battery_instance, 15.8, 15.9, float(c), 0.0, 0.0, 25.0,
                                       0.01)))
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


# ---------------------------------------------------------------- a generated fleet

#: Classes of logs in the generated fleet: what is wrong with them and what the fleet must say.
#: ``check``: the check that must grade ``grade``; ``verdict``: the least severe verdict allowed
#: (``exact`` when it must be exactly that).
CLASSES = {
    "healthy": {"verdict": "ok", "exact": True},
    # A stale calibration shows as the heading against a fresh calibration or, when none is possible, as the
    # onboard-corrected field changing with attitude (LogAnalyzer's test): one of them must fail.
    "stale": {"check": ("onboard_heading_deg", "field_change_pct"), "grade": "fail", "verdict": "fail"},
    "anomaly": {"check": "field_ratio", "grade": "fail", "verdict": "fail"},
    "motor-warn": {"check": "interference_pct", "grade": "warn", "verdict": "warn"},
    "motor-fail": {"check": "interference_pct", "grade": "fail", "verdict": "fail"},
    "big-offsets": {"check": "offset_mg", "grade": "fail", "verdict": "fail"},
    "no-gps": {"verdict": "ok", "exact": True},
    "no-power": {"verdict": "ok", "exact": True},
    "throttle-only": {"verdict": "ok", "exact": True},
    "truncated": {"verdict": "warn"},
    "garbage": {"verdict": "unreadable", "exact": True},
    "empty": {"verdict": "unreadable", "exact": True},
    "header": {"verdict": "unreadable", "exact": True},
}
#: How many of each in a fleet of 200 (the rest healthy).
MIX = {"stale": 14, "anomaly": 12, "motor-warn": 10, "motor-fail": 10, "big-offsets": 10, "no-gps": 12,
       "no-power": 12, "throttle-only": 12, "truncated": 8, "garbage": 4, "empty": 3, "header": 3}


def _rosbag(spec, path, t, w, u, raw, acc) -> str:
    """A rosbag2 folder (MCAP): Imu, MagneticField (Tesla), NavSatFix and BatteryState; returns its .mcap file."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    T = store.types
    flu = np.array([1.0, -1.0, -1.0])                  # body FRD -> ROS FLU (REP-103)
    t0 = spec.when.timestamp()
    topics = {"/imu/data_raw": "sensor_msgs/msg/Imu", "/imu/mag": "sensor_msgs/msg/MagneticField"}
    if spec.gps:
        topics["/fix"] = "sensor_msgs/msg/NavSatFix"
    if spec.battery:
        topics["/battery"] = "sensor_msgs/msg/BatteryState"
    V3 = T["geometry_msgs/msg/Vector3"]

    def header(ts):
        sec = int(np.floor(ts))
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=sec, nanosec=int(round((ts - sec) * 1e9)) % 1_000_000_000), frame_id="base_link")

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as wr:
        conns = {k: wr.add_connection(k, v, typestore=store) for k, v in topics.items()}

        def put(topic, ts, msg):
            wr.write(conns[topic], int(round(ts * 1e9)), store.serialize_cdr(msg, topics[topic]))

        for i, ti in enumerate(t):
            ts = t0 + float(ti)
            a, g, m = acc[i] * flu, w[i] * flu, raw[i] * flu * 1e-4        # m/s^2, rad/s, Gauss -> Tesla
            put("/imu/data_raw", ts, T["sensor_msgs/msg/Imu"](
                header=header(ts), orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=np.r_[-1.0, np.zeros(8)],
                angular_velocity=V3(x=g[0], y=g[1], z=g[2]), angular_velocity_covariance=np.zeros(9),
                linear_acceleration=V3(x=a[0], y=a[1], z=a[2]), linear_acceleration_covariance=np.zeros(9)))
            put("/imu/mag", ts, T["sensor_msgs/msg/MagneticField"](
                header=header(ts), magnetic_field=V3(x=m[0], y=m[1], z=m[2]), magnetic_field_covariance=np.zeros(9)))
            if spec.gps and i % 10 == 0:
                put("/fix", ts, T["sensor_msgs/msg/NavSatFix"](
                    header=header(ts), status=T["sensor_msgs/msg/NavSatStatus"](status=0, service=1),
                    latitude=spec.lat, longitude=spec.lon, altitude=spec.alt_m, position_covariance=np.zeros(9),
                    position_covariance_type=0))
            if spec.battery and i % 2 == 0:
                put("/battery", ts, T["sensor_msgs/msg/BatteryState"](
                    header=header(ts), voltage=15.8, temperature=25.0, current=-float(u[i]),   # ROS: < 0 discharging
                    charge=float("nan"), capacity=float("nan"), design_capacity=5.0, percentage=0.8,
                    power_supply_status=2, power_supply_health=1, power_supply_technology=3, present=True,
                    cell_voltage=np.array([3.95] * 4, np.float32), cell_temperature=np.array([], np.float32),
                    location="main", serial_number=spec.vehicle))
    return str(next(path.glob("*.mcap")))


def _soft(rng, spread=0.04):
    a = np.eye(3) + spread * rng.normal(size=(3, 3))
    return 0.5 * (a + a.T)


def fleet_specs(count: int = 200, seed: int = 0, n: int = 300) -> list:
    """``count`` log specs: 20 vehicles, positions and dates around the world, the classes of :data:`MIX`."""
    rng = np.random.default_rng(seed)
    kinds = []
    for k, m in MIX.items():
        kinds += [k] * max(1, round(m * count / 200))
    kinds = (kinds + ["healthy"] * count)[:count]
    rng.shuffle(kinds)
    vehicles = []
    for v in range(20):
        fmt = "ulog" if v % 2 == 0 else "dataflash"
        vehicles.append({"fmt": fmt, "id": str(100000 + v), "sysid": 1 + v % 5, "b": rng.normal(0, 0.06, 3),
                         "a": _soft(rng), "drift": rng.normal(0, 0.002, 3)})
    specs = []
    for i, kind in enumerate(kinds):
        v = vehicles[i % len(vehicles)]
        life = rng.uniform(0, 1)
        when = datetime(2025, 1, 1, tzinfo=timezone.utc) + (datetime(2029, 6, 1, tzinfo=timezone.utc) -
                                                             datetime(2025, 1, 1, tzinfo=timezone.utc)) * life
        when = when.replace(microsecond=0)
        b = v["b"] + v["drift"] * life * 4            # the hard iron drifts over the vehicle's life
        lat, lon, alt = float(rng.uniform(-60, 60)), float(rng.uniform(-180, 180)), float(rng.uniform(0, 2500))
        k = rng.normal(0, 0.00015, 3)                  # a little interference everywhere
        onboard_b = b.copy()
        scale = 1.0
        if kind == "stale":
            # Offsets off by 60 % of the local horizontal field: up to 37 deg of heading, far beyond 10 deg RMS.
            h = _wmm_horizontal(lat, lon, alt, when)
            onboard_b = b + 0.6 * h * np.array([np.cos(life * 7), np.sin(life * 7), 0.0])
        elif kind == "anomaly":
            scale = 1.5
        elif kind in ("motor-warn", "motor-fail"):
            # 40 % (warn) or 80 % (fail) of the local field at the largest current (about 28 A).
            share = 0.40 if kind == "motor-warn" else 0.80
            k = _direction(rng) * share * _wmm_field(lat, lon, alt, when) / MAX_CURRENT_A
        elif kind == "big-offsets":
            b = _direction(rng) * 0.62
            onboard_b = b.copy()
        spec = LogSpec(name=f"log{i:04d}_{kind}", fmt=v["fmt"], vehicle=v["id"], system_id=v["sysid"],
                       lat=lat, lon=lon, alt_m=alt, when=when, offset=b, soft=v["a"], k=k,
                       onboard_offset=onboard_b, onboard_soft=np.linalg.inv(v["a"]), field_scale=scale,
                       gps=kind != "no-gps", battery=kind not in ("no-power", "throttle-only"),
                       throttle=kind != "no-power",
                       broken=kind if kind in ("truncated", "garbage", "empty", "header") else None,
                       n=n, seed=seed * 100000 + i, expect=dict(CLASSES[kind], kind=kind),
                       cal_slot=1 if v["fmt"] == "ulog" and (i % len(vehicles)) % 4 == 2 else 0)
        specs.append(spec)
    return specs


#: The generated current peaks near this (4 + 24 A and noise).
MAX_CURRENT_A = 28.0


def _wmm_field(lat, lon, alt, when):
    from ecompass import wmm

    return wmm.field_at(lat, lon, alt / 1000.0, when.date()).intensity_gauss


def _wmm_horizontal(lat, lon, alt, when):
    from ecompass import wmm

    return wmm.field_at(lat, lon, alt / 1000.0, when.date()).horizontal_gauss


def _direction(rng):
    d = rng.normal(size=3)
    d[2] *= 0.3                                     # mostly horizontal: what turns the heading
    return d / np.linalg.norm(d)


def write_fleet(folder, count: int = 200, seed: int = 0, n: int = 300) -> list:
    """Write a generated fleet into ``folder`` (one subfolder per vehicle); returns ``[(path, spec)]``."""
    out = []
    for spec in fleet_specs(count, seed, n):
        sub = folder / f"vehicle_{spec.vehicle}"
        sub.mkdir(parents=True, exist_ok=True)
        out.append((write_log(spec, sub), spec))
    return out
