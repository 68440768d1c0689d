"""Line formats of a live stream, detected from the lines themselves.

Formats:

``motioncal-raw``
    ``Raw:ax,ay,az,gx,gy,gz,mx,my,mz``, int16 counts at MotionCal's fixed
    scaling (8192 counts/g, 16 counts/(deg/s), 10 counts/uT).
``motioncal-uni``
    ``Uni:`` followed by nine floats in Adafruit's unified-sensor units:
    accelerometer m/s^2, gyro rad/s, magnetometer uT.
``columns``
    Numbers separated by commas, tabs, semicolons or spaces: 6 columns
    (``ax ay az mx my mz``, the application note's order), 7 (``t`` first),
    9 (``ax ay az gx gy gz mx my mz``) or 10 (``t`` first), integers or
    floats, with or without a header line (named as ``ecompass calibrate``
    names columns: ``t, ax, acc_x, mag_x, gyro_x`` ...). Units are then the
    convention flags' or detected, as for a file.

The format is locked when :data:`LOCK_LINES` consecutive lines agree; the
lines seen before are parsed again under it, so nothing is lost. Lines that
do not parse under the locked format (boot messages, cut lines, echoes) are
counted by kind, never fatal.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from ..io import motioncal as mc
from ..io.columns import ALIASES, TIME_UNITS, canonical

LOCK_LINES = 5
#: Lines kept while the format is not locked yet (older ones count as garbage).
PENDING_MAX = 200
STANDARD_GRAVITY = 9.80665

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_UNI = re.compile(r"Uni:\s*(" + _NUM + r"(?:\s*,\s*" + _NUM + r"){8})\s*$")
_SEP = re.compile(r"\s*[,;\t]\s*|\s+")
_NUMERIC = re.compile(r"^\s*" + _NUM + r"(?:(?:\s*[,;\t]\s*|\s+)" + _NUM + r")*\s*$")
_LOOKUP = {alias: key for key, names in ALIASES.items() for alias in names}
_HEADERLESS = {6: ["ax", "ay", "az", "mx", "my", "mz"], 7: ["t", "ax", "ay", "az", "mx", "my", "mz"],
               9: ["ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"],
               10: ["t", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"]}


@dataclass
class Batch:
    """Parsed samples in the stream's own units (after the format's fixed scaling).

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds from the stream's own time column, NaN where it has none.
    accel, mag : numpy.ndarray, shape (N, 3)
        In the units of ``conventions`` (or unknown: detected later).
    gyro : numpy.ndarray, shape (N, 3)
        rad/s; NaN where the format has no gyro.
    """

    t: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    mag: np.ndarray

    def __len__(self):
        return len(self.t)

    @staticmethod
    def empty() -> "Batch":
        z = np.zeros((0, 3))
        return Batch(np.zeros(0), z, z.copy(), z.copy())

    @staticmethod
    def concat(batches) -> "Batch":
        batches = [b for b in batches if len(b)]
        if not batches:
            return Batch.empty()
        return Batch(*(np.concatenate([getattr(b, k) for b in batches]) for k in ("t", "accel", "gyro", "mag")))


@dataclass
class Format:
    """A detected line format.

    Attributes
    ----------
    name : {"motioncal-raw", "motioncal-uni", "columns"}
    columns : dict
        Column index of ``t, ax..az, gx..gz, mx..mz`` (``columns`` format).
    ncol : int
        Fields per line.
    t_scale : float
        Seconds per unit of the time column.
    conventions : dict
        What the format fixes (units), as in :attr:`ecompass.recording.Recording.conventions`.
    header : str or None
        The header line, when there was one.
    why : str
        What the detection saw.
    """

    name: str
    columns: dict = field(default_factory=dict)
    ncol: int = 0
    t_scale: float = 1.0
    conventions: dict = field(default_factory=dict)
    header: str | None = None
    why: str = ""

    def describe(self) -> str:
        if self.name == "motioncal-raw":
            return "MotionCal Raw: lines (int16 counts: accel 8192/g, gyro 16/(deg/s), mag 10/uT)"
        if self.name == "motioncal-uni":
            return "MotionCal Uni: lines (accel m/s^2, gyro rad/s, mag uT)"
        cols = ",".join(k for k, _ in sorted(self.columns.items(), key=lambda kv: kv[1]))
        return f"{self.ncol} number columns ({cols}){' with a header' if self.header else ', no header'}"


def _cells(line: str) -> list[str]:
    return [c for c in _SEP.split(line.strip()) if c != ""]


def classify(line: str) -> tuple[str, object] | None:
    """What one line looks like: ``("raw", None)``, ``("uni", None)``, ``("columns", n)``,
    ``("header", columns)`` or None (garbage)."""
    if "Raw:" in line:
        return ("raw", None)
    if "Uni:" in line:
        return ("uni", None)
    if _NUMERIC.match(line):
        n = len(_cells(line))
        return ("columns", n) if n in _HEADERLESS else None
    cols = header_columns(line)
    if cols is not None:
        return ("header", cols)
    return None


def header_columns(line: str):
    """Column map of a header line, or None when it is not one."""
    cells = _cells(line)
    if len(cells) not in _HEADERLESS:
        return None
    columns, t_scale = {}, 1.0
    for j, c in enumerate(cells):
        key = canonical(c)
        if key in TIME_UNITS and "t" not in columns:
            columns["t"], t_scale = j, TIME_UNITS[key]
        elif key in _LOOKUP and _LOOKUP[key] not in columns:
            columns[_LOOKUP[key]] = j
    if not all(k in columns for k in ("ax", "ay", "az", "mx", "my", "mz")):
        return None
    columns["_t_scale"] = t_scale
    columns["_ncol"] = len(cells)
    return columns


class LineDecoder:
    """Detects the format of a line stream and parses lines into :class:`Batch` es.

    Attributes
    ----------
    format : Format or None
        Once locked.
    counts : dict
        ``samples`` parsed; skipped lines by kind: ``garbage`` (not the
        format: boot text, noise), ``partial`` (a cut or out-of-range
        record), ``echo`` (MotionCal ``Cal1:``/``Cal2:``), ``overlong``.
    """

    def __init__(self):
        self.format: Format | None = None
        self._pending: list[str] = []
        self._header: dict | None = None
        self._header_line: str | None = None
        self.counts = {"samples": 0, "garbage": 0, "partial": 0, "echo": 0, "overlong": 0}

    @property
    def skipped(self) -> int:
        return sum(v for k, v in self.counts.items() if k != "samples")

    def feed(self, lines: list[str]) -> Batch:
        """Parse ``lines``; returns the samples they hold (none until the format is locked)."""
        if self.format is None:
            lines = self._detect(lines)
            if self.format is None:
                return Batch.empty()
        out = self._parse(lines)
        self.counts["samples"] += len(out)
        return out

    # ------------------------------------------------------------ detection
    def _detect(self, lines):
        for k, line in enumerate(lines):
            if not line.strip():
                continue
            kind = classify(line)
            if kind is not None and kind[0] == "header":
                self._header, self._header_line = kind[1], line
                continue
            self._pending.append(line)
            if len(self._pending) > PENDING_MAX:
                self._pending.pop(0)
                self.counts["garbage"] += 1
            fmt = self._try_lock()
            if fmt is not None:
                self.format = fmt
                rest = self._pending + lines[k + 1:]
                self._pending = []
                return rest
        return []

    def _try_lock(self):
        last = self._pending[-LOCK_LINES:]
        if len(last) < LOCK_LINES:
            return None
        kinds = [classify(x) for x in last]
        if any(k is None for k in kinds) or len({k for k in kinds}) != 1:
            return None
        kind, n = kinds[0]
        if kind == "raw":
            if len(mc.parse_lines(last)[0]) < LOCK_LINES - 1:
                return None
            return Format("motioncal-raw", ncol=9, conventions=dict(mc.CONVENTIONS),
                          why=f"{LOCK_LINES} consecutive 'Raw:' lines")
        if kind == "uni":
            return Format("motioncal-uni", ncol=9, conventions={"accel_units": "m/s2", "mag_units": "ut"},
                          why=f"{LOCK_LINES} consecutive 'Uni:' lines")
        hdr = self._header
        if hdr is not None and hdr["_ncol"] == n:
            cols = {k: v for k, v in hdr.items() if not k.startswith("_")}
            return Format("columns", cols, n, hdr["_t_scale"], {}, self._header_line.strip(),
                          f"header line and {LOCK_LINES} lines of {n} numbers")
        cols = {k: j for j, k in enumerate(_HEADERLESS[n])}
        return Format("columns", cols, n, 1.0, {}, None, f"{LOCK_LINES} consecutive lines of {n} numbers, no header")

    # -------------------------------------------------------------- parsing
    def _parse(self, lines) -> Batch:
        f = self.format
        if f.name == "motioncal-raw":
            return self._parse_raw(lines)
        if f.name == "motioncal-uni":
            return self._parse_uni(lines)
        return self._parse_columns(lines)

    def _parse_raw(self, lines):
        good = []
        for line in lines:
            if not line.strip():
                continue
            if "Raw:" not in line:
                if mc._ECHO.match(line):
                    self.counts["echo"] += 1
                else:
                    self.counts["garbage"] += 1
                continue
            good.append(line)
        if not good:
            return Batch.empty()
        counts, _, skipped = mc.parse_lines(good)
        self.counts["partial"] += skipped["partial"]
        n = len(counts)
        return Batch(np.full(n, np.nan), counts[:, 0:3] / mc.ACCEL_COUNTS_PER_G,
                     np.radians(counts[:, 3:6] / mc.GYRO_COUNTS_PER_DEG_S), counts[:, 6:9] / mc.MAG_COUNTS_PER_UT)

    def _parse_uni(self, lines):
        rows = []
        for line in lines:
            if not line.strip():
                continue
            k = line.rfind("Uni:")
            if k < 0:
                self.counts["echo" if mc._ECHO.match(line) else "garbage"] += 1
                continue
            m = _UNI.match(line, k)
            if not m:
                self.counts["partial"] += 1
                continue
            rows.append([float(v) for v in m.group(1).split(",")])
        a = np.asarray(rows, float).reshape(-1, 9)
        return Batch(np.full(len(a), np.nan), a[:, 0:3], a[:, 3:6], a[:, 6:9])

    def _parse_columns(self, lines):
        f = self.format
        rows = []
        for line in lines:
            if not line.strip():
                continue
            if not _NUMERIC.match(line):
                if self._header_line is not None and line.strip() == self._header_line.strip():
                    continue       # the device restarted and printed its header again
                self.counts["garbage"] += 1
                continue
            cells = _cells(line)
            if len(cells) != f.ncol:
                self.counts["partial"] += 1
                continue
            rows.append([float(c) for c in cells])
        a = np.asarray(rows, float).reshape(-1, f.ncol)
        c = f.columns

        def pick(keys):
            if all(k in c for k in keys):
                return a[:, [c[k] for k in keys]]
            return np.full((len(a), 3), np.nan)

        t = a[:, c["t"]] * f.t_scale if "t" in c else np.full(len(a), np.nan)
        return Batch(t, pick(("ax", "ay", "az")), pick(("gx", "gy", "gz")), pick(("mx", "my", "mz")))
