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
