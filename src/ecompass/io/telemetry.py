"""Flight telemetry beside the IMU: GPS position and date, battery current, throttle, parameters, ids.

What the motor-interference fit and the fleet health check need from a log,
besides the magnetometer and accelerometer that :func:`ecompass.io.read`
returns. Times are the log's own clock in seconds, the same clock as
``Recording.t + Recording.info["t0_s"]``.

PX4 ULog (``pyulog``):

- GPS: ``vehicle_gps_position`` or ``sensor_gps`` (``lat``/``lon`` in 1e-7 deg and
  ``alt`` in mm in older PX4, ``latitude_deg``/``longitude_deg``/``altitude_msl_m``
  in newer), fixes with ``fix_type >= 3``; the date from ``time_utc_usec``.
- current: ``battery_status.current_a`` (A; negative values = unknown).
- throttle: ``actuator_controls_0.control[3]`` (older PX4, 0..1), else the mean of the
  finite ``actuator_motors.control[i]`` (newer PX4, 0..1).
- parameters: the initial ones; ids: ``MAV_SYS_ID`` and the ``sys_uuid`` info field.

ArduPilot DataFlash (``pymavlink``, through the DataFlash reader's table access):

- GPS: ``GPS`` (``Lat``/``Lng`` deg, ``Alt`` m, ``Status >= 3``), date from ``GWk``/``GMS``.
- current: ``BAT.Curr`` (A), older logs ``CURR.Curr``.
- throttle: ``CTUN.ThO`` (0..1), else the mean of ``RCOU.C1..C4`` mapped from 1000..2000 us to 0..1.
- parameters: ``PARM``; ids: ``SYSID_THISMAV``, and the board id from ``MSG`` text where logged.

ROS bags (``rosbags``, as :mod:`ecompass.io.rosbag` opens them):

- GPS: ``sensor_msgs/NavSatFix`` (``latitude``/``longitude`` deg, ``altitude`` m above the
  WGS84 ellipsoid, fixes with ``status.status >= 0``); the date from the first fix's
  ``header.stamp`` (Unix time).
- current: ``sensor_msgs/BatteryState.current`` with its sign turned (ROS gives it negative
  while discharging), A; with several topics the first in name order.
- no throttle, parameters or ids.

The battery current of the first battery is read (ULog ``battery_status`` instance 0,
DataFlash ``BAT`` ``Inst`` 0), else the only one logged; ``battery`` picks another.
"""
from __future__ import annotations

import contextlib
import io as _io
from dataclasses import dataclass, field
from datetime import datetime, timedelta, timezone

import numpy as np

from ..errors import UserError

#: GPS week 0 started here; GPS time runs ahead of UTC by the leap seconds since 1980.
GPS_EPOCH = datetime(1980, 1, 6, tzinfo=timezone.utc)
GPS_LEAP_SECONDS = 18
#: PWM range ArduPilot maps to 0..1 throttle (RCn_MIN/MAX defaults).
PWM_MIN, PWM_MAX = 1000.0, 2000.0
ULOG_TOPICS = ["vehicle_gps_position", "sensor_gps", "battery_status", "actuator_controls_0", "actuator_motors"]


@dataclass
class Series:
    """A time series: ``t`` in seconds (the log's clock) and ``v`` in the named unit."""

    t: np.ndarray
    v: np.ndarray
    source: str = ""
    #: Battery instance of a current (ULog battery_status instance, DataFlash BAT Inst, a bag's BatteryState
    #: topic in name order); None for other series.
    instance: int | None = None

    def at(self, t: np.ndarray) -> np.ndarray:
        """Linear interpolation at ``t`` (NaN outside the series)."""
        t = np.asarray(t, float)
        o = np.argsort(self.t, kind="stable")
        tt, vv = self.t[o], self.v[o]
        ok = np.isfinite(vv)
        if ok.sum() < 2:
            return np.full(t.shape, np.nan)
        return np.interp(t, tt[ok], vv[ok], left=np.nan, right=np.nan)


@dataclass
class Telemetry:
    """What a log says besides the IMU.

    Attributes
    ----------
    gps : dict or None
        ``t`` (s), ``lat``, ``lon`` (deg), ``alt_m`` (m above mean sea level) of the valid fixes.
    utc_start : datetime or None
        UTC date and time of the first valid GPS fix.
    current : Series or None
        Battery current, A.
    throttle : Series or None
        Throttle, 0..1.
    params : dict
        Logged parameters (initial values).
    system_id : int or None
        MAVLink system id (``MAV_SYS_ID`` / ``SYSID_THISMAV``).
    vehicle_id : str or None
        Hardware identity where the log has one (PX4 ``sys_uuid``).
    notes : list of str
    """

    gps: dict | None = None
    utc_start: datetime | None = None
    current: Series | None = None
    throttle: Series | None = None
    params: dict = field(default_factory=dict)
    system_id: int | None = None
    vehicle_id: str | None = None
    notes: list = field(default_factory=list)

    def position(self):
        """Median latitude, longitude (deg) and altitude (m), or None."""
        if not self.gps or len(self.gps["lat"]) == 0:
            return None
        return (float(np.median(self.gps["lat"])), float(np.median(self.gps["lon"])),
                float(np.median(self.gps["alt_m"])))

    def series(self, kind: str) -> Series | None:
        return {"current": self.current, "throttle": self.throttle}[kind]


def read_telemetry(path: str, battery: int | None = None) -> Telemetry:
    """Telemetry of a ULog, DataFlash log or ROS bag (other formats have none: an empty :class:`Telemetry`).

    Parameters
    ----------
    path : str
    battery : int, optional
        Battery whose current is read: ULog ``battery_status`` instance, DataFlash
        ``BAT`` ``Inst``, or a bag's ``BatteryState`` topic in name order (default:
        0, else the only one logged; a note says which).
    """
    from . import sniff

    found = sniff(path)
    kind = found[0] if found else None
    if kind is None and str(path).lower().endswith(".ulg"):
        kind = "ulog"
    if kind == "ulog":
        return _ulog(path, battery)
    if kind == "dataflash":
        return _dataflash(path, battery)
    if kind == "rosbag":
        return _rosbag(path, battery)
    return Telemetry(notes=["no telemetry: the format logs no GPS, battery or throttle"])


def _battery_choice(path: str, have: list, battery: int | None, what: str, notes: list) -> int:
    """The battery instance to read: ``battery`` if logged, else 0, else the lowest logged (with a note)."""
    have = sorted(have)
    if battery is not None:
        if battery not in have:
            raise UserError(f"{path}: --battery {battery}: the log has {what} instance(s) "
                            f"{', '.join(map(str, have))}")
        return battery
    pick = 0 if 0 in have else have[0]
    if len(have) > 1 or pick != 0:
        notes.append(f"battery current from {what} instance {pick} (the log has {', '.join(map(str, have))}); "
                     "--battery N picks another")
    return pick


# ---------------------------------------------------------------- ULog

def _ulog(path: str, battery: int | None = None) -> Telemetry:
    try:
        from pyulog import ULog
    except ImportError:
        raise UserError(f"{path}: reading PX4 ULog needs pyulog; pip install 'ecompass[px4]'") from None
    sink = _io.StringIO()
    try:
        with contextlib.redirect_stdout(sink):
            ulog = ULog(path, message_name_filter_list=ULOG_TOPICS, disable_str_exceptions=True)
    except Exception as e:  # pyulog raises plain Exceptions and struct errors for bad files
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UserError(f"{path}: not a readable PX4 ULog file ({msg})") from None
    data = {}
    for d in ulog.data_list:
        if len(d.data.get("timestamp", [])):
            data.setdefault(d.name, {})[d.multi_id] = d.data
    tel = Telemetry(params=dict(ulog.initial_parameters))
    info = dict(getattr(ulog, "msg_info_dict", {}) or {})
    if info.get("sys_uuid"):
        tel.vehicle_id = str(info["sys_uuid"])
    if "MAV_SYS_ID" in tel.params:
        tel.system_id = int(tel.params["MAV_SYS_ID"])
    for name in ("vehicle_gps_position", "sensor_gps"):
        d = data.get(name, {}).get(0)
        if d is None:
            continue
        t = np.asarray(d["timestamp"], float) * 1e-6
        if "latitude_deg" in d:
            lat, lon = np.asarray(d["latitude_deg"], float), np.asarray(d["longitude_deg"], float)
            alt = np.asarray(d.get("altitude_msl_m", np.zeros_like(lat)), float)
        elif "lat" in d:
            lat, lon = np.asarray(d["lat"], float) * 1e-7, np.asarray(d["lon"], float) * 1e-7
            alt = np.asarray(d.get("alt", np.zeros_like(lat)), float) * 1e-3
        else:
            continue
        fix = np.asarray(d.get("fix_type", np.full(lat.shape, 3)), float)
        ok = (fix >= 3) & np.isfinite(lat) & np.isfinite(lon) & ~((lat == 0) & (lon == 0))
        tel.gps = {"t": t[ok], "lat": lat[ok], "lon": lon[ok], "alt_m": alt[ok], "source": name}
        utc = np.asarray(d.get("time_utc_usec", np.zeros_like(t)), float)[ok]
        if utc.size and np.any(utc > 0):
            first = float(utc[utc > 0][0])
            tel.utc_start = datetime.fromtimestamp(first * 1e-6, tz=timezone.utc)
        break
    bat = {i: d for i, d in data.get("battery_status", {}).items() if "current_a" in d}
    if bat:
        i = _battery_choice(path, list(bat), battery, "battery_status", tel.notes)
        d = bat[i]
        v = np.asarray(d["current_a"], float)
        v = np.where(v < 0, np.nan, v)        # PX4 logs -1 for "not measured"
        tel.current = Series(np.asarray(d["timestamp"], float) * 1e-6, v, f"battery_status[{i}].current_a",
                             instance=i)
    ac = data.get("actuator_controls_0", {}).get(0)
    if ac is not None and "control[3]" in ac:
        tel.throttle = Series(np.asarray(ac["timestamp"], float) * 1e-6, np.asarray(ac["control[3]"], float),
                              "actuator_controls_0.control[3]")
    else:
        am = data.get("actuator_motors", {}).get(0)
        if am is not None:
            cols = [k for k in am if k.startswith("control[")]
            if cols:
                c = np.column_stack([np.asarray(am[k], float) for k in cols])
                with np.errstate(all="ignore"):
                    used = np.isfinite(c).any(axis=0)
                    v = np.nanmean(c[:, used], axis=1) if used.any() else np.full(len(c), np.nan)
                tel.throttle = Series(np.asarray(am["timestamp"], float) * 1e-6, v,
                                      f"actuator_motors.control mean of {int(used.sum())} motors")
    return tel


# ---------------------------------------------------------------- DataFlash

def _dataflash(path: str, battery: int | None = None) -> Telemetry:
    from .dataflash import _decoding, _open, _params, _quiet, _table_binary, _table_text

    reader, binary, _ = _open(path)
    table = _table_binary if binary else _table_text
    with _decoding(path, reader), _quiet([]):
        gps = table(reader, "GPS")
        bat = table(reader, "BAT")
        curr = None if bat is not None else table(reader, "CURR")
        ctun = table(reader, "CTUN")
        rcou = table(reader, "RCOU") if ctun is None or "ThO" not in ctun else None
        params = _params(table(reader, "PARM"))
    tel = Telemetry(params=params)
    if "SYSID_THISMAV" in params:
        tel.system_id = int(params["SYSID_THISMAV"])
    if params.get("BRD_SERIAL_NUM"):
        tel.vehicle_id = f"BRD_SERIAL_NUM {int(params['BRD_SERIAL_NUM'])}"

    def t_of(tab):
        return np.asarray(tab["TimeUS"], float) * 1e-6 if "TimeUS" in tab else np.asarray(tab["TimeMS"], float) * 1e-3

    if gps is not None and "Lat" in gps and "Lng" in gps:
        if "I" in gps:
            sel = np.asarray(gps["I"]).astype(int) == 0
            gps = {k: np.asarray(v)[sel] for k, v in gps.items()}
        lat, lon = np.asarray(gps["Lat"], float), np.asarray(gps["Lng"], float)
        alt = np.asarray(gps.get("Alt", np.zeros_like(lat)), float)
        status = np.asarray(gps.get("Status", np.full(lat.shape, 3)), float)
        ok = (status >= 3) & np.isfinite(lat) & ~((lat == 0) & (lon == 0))
        tel.gps = {"t": t_of(gps)[ok], "lat": lat[ok], "lon": lon[ok], "alt_m": alt[ok], "source": "GPS"}
        if "GWk" in gps and "GMS" in gps:
            wk, ms = np.asarray(gps["GWk"], float)[ok], np.asarray(gps["GMS"], float)[ok]
            good = wk > 0
            if good.any():
                tel.utc_start = GPS_EPOCH + timedelta(weeks=float(wk[good][0]),
                                                      milliseconds=float(ms[good][0]) - 1000 * GPS_LEAP_SECONDS)
    src = bat if bat is not None else curr
    if src is not None and "Curr" in src:
        name = "BAT" if bat is not None else "CURR"
        i = 0
        if "Inst" in src:
            inst = np.asarray(src["Inst"]).astype(int)
            i = _battery_choice(path, list(set(inst.tolist())), battery, f"{name} Inst", tel.notes)
            src = {k: np.asarray(v)[inst == i] for k, v in src.items()}
            name += f"[Inst={i}]"
        elif battery not in (None, 0):
            raise UserError(f"{path}: --battery {battery}: the log's {name} messages have no Inst field "
                            "(one battery monitor)")
        tel.current = Series(t_of(src), np.asarray(src["Curr"], float), f"{name}.Curr", instance=i)
    if ctun is not None and "ThO" in ctun:
        tel.throttle = Series(t_of(ctun), np.asarray(ctun["ThO"], float), "CTUN.ThO")
    elif rcou is not None and all(f"C{i}" in rcou for i in range(1, 5)):
        pwm = np.column_stack([np.asarray(rcou[f"C{i}"], float) for i in range(1, 5)])
        v = np.clip((pwm.mean(axis=1) - PWM_MIN) / (PWM_MAX - PWM_MIN), 0.0, 1.0)
        tel.throttle = Series(t_of(rcou), v, "RCOU.C1..C4 mean, 1000..2000 us as 0..1")
    return tel


# ---------------------------------------------------------------- ROS bags

#: sensor_msgs types the bag telemetry reads (ROS1 names are normalised to these).
NAVSATFIX_TYPE = "sensor_msgs/msg/NavSatFix"
BATTERY_TYPE = "sensor_msgs/msg/BatteryState"


def _rosbag(path: str, battery: int | None = None) -> Telemetry:
    """GPS (``sensor_msgs/NavSatFix``) and battery current (``sensor_msgs/BatteryState``) of a bag."""
    from .rosbag import _first_line, _norm_type, open_bag

    tel = Telemetry()
    try:
        reader, conns, deserialize = open_bag(path)
    except UserError:
        raise
    except Exception as e:  # rosbags' own errors on a bad file; the reader says it in full
        raise UserError(f"{path}: not a readable ROS bag ({_first_line(e)})") from None
    try:
        fix_c = sorted((c for c in conns if _norm_type(c.msgtype) == NAVSATFIX_TYPE), key=lambda c: c.topic)
        bat_c = sorted((c for c in conns if _norm_type(c.msgtype) == BATTERY_TYPE), key=lambda c: c.topic)
        fix_topics, bat_topics = sorted({c.topic for c in fix_c}), sorted({c.topic for c in bat_c})
        if len(fix_topics) > 1:
            tel.notes.append(f"GPS from {fix_topics[0]} (the bag has NavSatFix topics {', '.join(fix_topics)})")
        if bat_topics and battery is not None and not 0 <= battery < len(bat_topics):
            raise UserError(f"{path}: --battery {battery}: the bag has {len(bat_topics)} BatteryState topic(s) "
                            f"({', '.join(bat_topics)}), numbered from 0 in that order")
        pick = 0 if battery is None else battery
        if len(bat_topics) > 1 and battery is None:
            tel.notes.append(f"battery current from {bat_topics[0]} (battery 0 of {', '.join(bat_topics)}, "
                             "in name order); --battery N picks another")
        want = [c for c in fix_c if c.topic == fix_topics[0]] if fix_topics else []
        want += [c for c in bat_c if c.topic == bat_topics[pick]] if bat_topics else []
        fix, cur = [], []
        for conn, bag_ns, raw in (reader.messages(connections=want) if want else []):
            msg = deserialize(raw, conn.msgtype)
            st = msg.header.stamp
            s = int(st.sec) + int(getattr(st, "nanosec", getattr(st, "nsec", 0))) * 1e-9
            t = s if s > 0 else bag_ns * 1e-9
            if _norm_type(conn.msgtype) == NAVSATFIX_TYPE:
                # status.status: -1 no fix, 0 fix, 1 SBAS, 2 GBAS.
                if int(msg.status.status) >= 0:
                    fix.append((t, msg.latitude, msg.longitude, msg.altitude))
            else:
                cur.append((t, -float(msg.current)))     # ROS: negative while discharging
    except UserError:
        raise
    except Exception as e:  # truncated chunks, bad records
        raise UserError(f"{path}: cannot read the bag's GPS or battery messages ({_first_line(e)}); "
                        "the file is truncated or corrupt") from None
    finally:
        try:
            reader.close()
        except Exception:
            pass
    if fix:
        a = np.asarray(fix, float)
        ok = np.all(np.isfinite(a), axis=1) & ~((a[:, 1] == 0) & (a[:, 2] == 0))
        a = a[ok]
        if len(a):
            tel.gps = {"t": a[:, 0], "lat": a[:, 1], "lon": a[:, 2], "alt_m": a[:, 3],
                       "source": f"{fix_topics[0]} (sensor_msgs/NavSatFix)"}
            # header.stamp is Unix time: the first fix's is its UTC date.
            tel.utc_start = datetime.fromtimestamp(float(a[0, 0]), tz=timezone.utc)
            tel.notes.append("GPS altitude: NavSatFix gives it above the WGS84 ellipsoid, not mean sea level "
                             "(tens of metres, nothing to the World Magnetic Model)")
    if cur:
        c = np.asarray(cur, float)
        tel.current = Series(c[:, 0], c[:, 1], f"{bat_topics[pick]} (sensor_msgs/BatteryState, -current)",
                             instance=pick)
    return tel
