"""A small ArduPilot DataFlash writer for tests (binary and text logs).

It follows the published log format: every message is the two header bytes
``0xA3 0x95``, a one-byte message type and a little-endian payload packed
by the type's format string. Types are declared by ``FMT`` messages (type
128) whose payload is ``Type (B), Length (B, whole message with header),
Name (char[4]), Format (char[16]), Columns (char[64])``. The text form
writes the same messages as comma-separated lines (``FMT, 128, 89, FMT,
BBnNZ, Type,Length,Name,Format,Columns``).

The struct table is written here from the format description, not taken
from pymavlink, so that pymavlink reading these files is a real check.
"""
from __future__ import annotations

import struct

HEAD = b"\xa3\x95"
FMT_TYPE = 128
#: Format character -> struct code and the divisor ArduPilot stores scaled values with.
STRUCT = {"b": ("b", 1), "B": ("B", 1), "h": ("h", 1), "H": ("H", 1), "i": ("i", 1), "I": ("I", 1),
          "f": ("f", 1), "d": ("d", 1), "n": ("4s", 1), "N": ("16s", 1), "Z": ("64s", 1),
          "c": ("h", 100), "C": ("H", 100), "e": ("i", 100), "E": ("I", 100), "L": ("i", 1e7),
          "M": ("B", 1), "q": ("q", 1), "Q": ("Q", 1)}

#: Message definitions as ArduPilot logs them (name, format, columns).
MAG = ("MAG", "QBhhhhhhhhhBI", "TimeUS,I,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOX,MOY,MOZ,Health,S")
MAG_OLD = ("MAG", "QhhhhhhhhhBI", "TimeUS,MagX,MagY,MagZ,OfsX,OfsY,OfsZ,MOfsX,MOfsY,MOfsZ,Health,S")
IMU = ("IMU", "QBffffffIIfBBHH", "TimeUS,I,GyrX,GyrY,GyrZ,AccX,AccY,AccZ,EG,EA,T,GH,AH,GHz,AHz")
PARM = ("PARM", "QNff", "TimeUS,Name,Value,Default")


def _struct(fmt: str) -> str:
    return "<" + "".join(STRUCT[c][0] for c in fmt)


def _enc(v, code):
    if code.endswith("s"):
        return v.encode("ascii") if isinstance(v, str) else bytes(v)
    return v


class DataFlashWriter:
    """Collect messages, then :meth:`save` them as a binary or text log."""

    def __init__(self):
        self.types = {}          # name -> (type id, format, columns)
        self.messages = []       # (name, values) in order
        self._next = 129
        self.define("FMT", "BBnNZ", "Type,Length,Name,Format,Columns", type_id=FMT_TYPE, emit=False)

    def define(self, name, fmt, columns, type_id=None, emit=True):
        """Declare a message type (writes its FMT message)."""
        tid = type_id if type_id is not None else self._next
        if type_id is None:
            self._next += 1
        self.types[name] = (tid, fmt, columns)
        if emit or name == "FMT":
            length = 3 + struct.calcsize(_struct(fmt))
            self.messages.append(("FMT", [tid, length, name, fmt, columns]))
        return tid

    def write(self, name, *values):
        """Append one message of a declared type; values in column order, in physical units."""
        tid, fmt, columns = self.types[name]
        if len(values) != len(fmt):
            raise ValueError(f"{name}: {len(fmt)} values expected, got {len(values)}")
        self.messages.append((name, list(values)))

    def binary(self) -> bytes:
        out = bytearray()
        for name, values in self.messages:
            tid, fmt, _ = self.types[name]
            codes = [STRUCT[c] for c in fmt]
            packed = []
            for (code, div), c, v in zip(codes, fmt, values):
                if div != 1:
                    v = int(round(v * div))
                elif code not in ("f", "d") and not code.endswith("s"):
                    v = int(v)
                packed.append(_enc(v, code))
            out += HEAD + bytes([tid]) + struct.pack(_struct(fmt), *packed)
        return bytes(out)

    def text(self) -> str:
        lines = []
        for name, values in self.messages:
            cells = []
            for v in values:
                cells.append(repr(float(v)) if isinstance(v, float) else str(v))
            lines.append(", ".join([name] + cells))
        return "\n".join(lines) + "\n"

    def save(self, path, text=False):
        if text:
            with open(path, "w") as f:
                f.write(self.text())
        else:
            with open(path, "wb") as f:
                f.write(self.binary())
        return path


def imu_row(t, g, a, healthy=1):
    """Fields of one ``IMU`` message after its name: time (us), instance 0, gyro (rad/s), accel (m/s^2)."""
    return (int(t), 0, *map(float, g), *map(float, a), 0, 0, 25.0, 1, healthy, 1000, 1000)


def px4_sample_as_dataflash(ulog_path, ofs=None):
    """The PX4 sample's ``sensor_combined`` as an ArduPilot DataFlash log.

    Parameters
    ----------
    ulog_path : str
        The PX4 sample log (``px4/sample.ulg``).
    ofs : tuple of 3 int, optional
        Onboard offsets, mG, as ArduPilot logs them: added to the field, logged in ``MAG.Ofs*`` and
        as ``PARM COMPASS_OFS_X``. None: no offsets and no PARM row.

    Returns
    -------
    writer : DataFlashWriter
    mag_mg : numpy.ndarray, shape (N, 3)
        Every row's magnetometer, mG, without the offsets.
    t_mag_us : numpy.ndarray, shape (N,)
        Magnetometer timestamps, us.
    new : numpy.ndarray of bool, shape (N,)
        Rows that carry a new magnetometer sample (the ones written as MAG).
    """
    import numpy as np
    from pyulog import ULog

    d = ULog(str(ulog_path), message_name_filter_list=["sensor_combined"]).get_dataset("sensor_combined").data
    ts = d["timestamp"].astype(np.int64)
    tm = ts + d["magnetometer_timestamp_relative"].astype(np.int64)
    new = np.r_[True, np.diff(tm) != 0]
    acc = np.column_stack([d[f"accelerometer_m_s2[{i}]"] for i in range(3)])
    gyr = np.column_stack([d[f"gyro_rad[{i}]"] for i in range(3)])
    mag_mg = np.round(np.column_stack([d[f"magnetometer_ga[{i}]"] for i in range(3)]) * 1000).astype(int)
    w = DataFlashWriter()
    for spec in (PARM, IMU, MAG):
        w.define(*spec)
    if ofs is not None:
        w.write("PARM", 0, "COMPASS_OFS_X", float(ofs[0]), 0.0)
    o = (0, 0, 0) if ofs is None else tuple(ofs)
    events = sorted([(int(t), 0, i) for i, t in enumerate(ts)] + [(int(tm[i]), 1, i) for i in np.nonzero(new)[0]])
    for t, kind, i in events:
        if kind == 0:
            w.write("IMU", *imu_row(t, gyr[i], acc[i]))
        else:
            w.write("MAG", t, 0, *(mag_mg[i] + np.asarray(o)), *o, 0, 0, 0, 1, t)
    return w, mag_mg, tm, new
