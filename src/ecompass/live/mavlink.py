"""MAVLink: IMU messages from an autopilot or a simulator in, parameters out.

Messages read, with the units the MAVLink common set defines for them:

``HIGHRES_IMU``   accelerometer m/s^2, gyro rad/s, magnetometer gauss
``SCALED_IMU``, ``SCALED_IMU2``, ``SCALED_IMU3``   mG, mrad/s, mgauss
``RAW_IMU``       "raw" values; ArduPilot fills them in mG, mrad/s and mgauss, which is what is assumed

The accelerometer of an autopilot reads specific force in FRD body axes.
The first of these messages seen picks the message stream used (one
sensor); the others are ignored and counted. ``PARAM_VALUE`` messages are
handed to :mod:`ecompass.live.sendback` for the read-back.
"""
from __future__ import annotations

import queue
import time

import numpy as np

from ..errors import UserError
from .lineformat import Batch
from .sources import Source

#: message -> (accel per unit in g or m/s^2 per unit, gyro rad/s per unit, mag gauss per unit)
SCALES = {
    "HIGHRES_IMU": (1.0, 1.0, 1.0, "m/s2"),
    "SCALED_IMU": (1e-3, 1e-3, 1e-3, "g"),
    "SCALED_IMU2": (1e-3, 1e-3, 1e-3, "g"),
    "SCALED_IMU3": (1e-3, 1e-3, 1e-3, "g"),
    "RAW_IMU": (1e-3, 1e-3, 1e-3, "g"),
}
MAV_AUTOPILOT = {3: "ardupilot", 12: "px4"}


class MavlinkSource(Source):
    """A pymavlink connection delivering IMU samples."""

    kind = "samples"

    def __init__(self, spec, connection, message=None):
        super().__init__(spec)
        try:
            from pymavlink import mavutil
        except ImportError:
            raise UserError(f"{spec}: MAVLink needs pymavlink: pip install 'ecompass[live]'") from None
        try:
            self.conn = mavutil.mavlink_connection(connection, source_system=254, source_component=190)
        except Exception as e:   # pymavlink raises anything from OSError to ValueError for a bad string
            raise UserError(f"{spec}: cannot open MAVLink connection {connection!r} ({e}); use e.g. "
                            "mavlink:udpin:0.0.0.0:14550 or mavlink:/dev/ttyACM0") from None
        self.connection = connection
        self.message = message
        self.autopilot = None
        self.target = None
        self.params: queue.Queue = queue.Queue()
        self.ignored = 0
        self.conventions = {"accel_convention": "specific-force", "mag_units": "gauss"}

    def read(self, timeout):
        rows = []
        end = time.monotonic() + timeout
        while True:
            m = self.conn.recv_match(blocking=False)
            if m is None:
                if rows or time.monotonic() >= end:
                    break
                time.sleep(0.002)
                continue
            typ = m.get_type()
            if typ == "HEARTBEAT" and self.autopilot is None and m.autopilot in MAV_AUTOPILOT:
                # The autopilot's own heartbeat (a GCS or a camera sends others): its id is the target.
                self.target = (m.get_srcSystem(), m.get_srcComponent())
                self.autopilot = MAV_AUTOPILOT[m.autopilot]
            elif typ == "PARAM_VALUE":
                self.params.put(m)
            elif typ in SCALES:
                if self.message is None:
                    self.message = typ
                    self.conventions["accel_units"] = SCALES[typ][3]
                if typ != self.message:
                    self.ignored += 1
                    continue
                if self.target is None:
                    self.target = (m.get_srcSystem(), m.get_srcComponent())
                rows.append(_row(m, typ))
        if not rows:
            return Batch.empty()
        a = np.asarray(rows, float)
        return Batch(a[:, 0], a[:, 1:4], a[:, 4:7], a[:, 7:10])

    def set_param(self, name: str, value: float) -> None:
        sysid, comp = self.target or (1, 1)
        self.conn.mav.param_set_send(sysid, comp, name.encode(), float(value), 9)   # 9 = MAV_PARAM_TYPE_REAL32

    def request_param(self, name: str) -> None:
        sysid, comp = self.target or (1, 1)
        self.conn.mav.param_request_read_send(sysid, comp, name.encode(), -1)

    def close(self):
        self.conn.close()

    def describe(self):
        who = f", {self.autopilot}" if self.autopilot else ""
        return f"MAVLink {self.connection} ({self.message or 'waiting for IMU messages'}{who})"


def _row(m, typ):
    ka, kg, km, _ = SCALES[typ]
    t = getattr(m, "time_usec", None)
    t = t * 1e-6 if t is not None else m.time_boot_ms * 1e-3
    return [t, m.xacc * ka, m.yacc * ka, m.zacc * ka, m.xgyro * kg, m.ygyro * kg, m.zgyro * kg,
            m.xmag * km, m.ymag * km, m.zmag * km]
