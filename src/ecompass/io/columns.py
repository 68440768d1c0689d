"""Column names and layouts shared by the table readers (text, ``.npy``, Parquet, MATLAB).

Names are matched case-insensitively, ignoring ``_``, ``-``, spaces and a
trailing unit in brackets, against the aliases below. A table without
names must have 6 columns (``ax ay az mx my mz``, the note's order), 7
(``t`` first), 9 (``ax ay az gx gy gz mx my mz``, the MotionCal and BROAD
order) or 10 (``t`` first).
"""
from __future__ import annotations

import re

import numpy as np

from ..errors import UserError
from ..recording import Recording

_AXES = "xyz"
ALIASES = {"t": ["t", "time", "times", "timestamp", "ts", "sec", "seconds", "timesec"]}
for _a in _AXES:
    ALIASES["a" + _a] = [p + _a for p in ("a", "acc", "accel", "accelerometer", "acceleration", "lin")]
    ALIASES["m" + _a] = [p + _a for p in ("m", "mag", "magn", "magnetometer", "magnetic", "b", "field")]
    ALIASES["g" + _a] = [p + _a for p in ("g", "gyr", "gyro", "gyroscope", "w", "omega", "rate")]
#: Time columns in other units: name -> seconds per unit.
TIME_UNITS = {"tms": 1e-3, "timems": 1e-3, "timestampms": 1e-3, "tus": 1e-6, "timeus": 1e-6,
              "timestampus": 1e-6, "tns": 1e-9, "timens": 1e-9, "timestampns": 1e-9}
#: Names that say a column counts samples, not seconds: taken as no time at all.
SAMPLE_NUMBERS = {"sample", "samples", "index", "idx", "n", "row", "samplenumber", "sampleindex"}
_LOOKUP = {alias: key for key, names in ALIASES.items() for alias in names}
REQUIRED = ("ax", "ay", "az", "mx", "my", "mz")
GYRO = ("gx", "gy", "gz")
#: Positional layouts by column count.
LAYOUTS = {6: ["ax", "ay", "az", "mx", "my", "mz"],
           7: ["t", "ax", "ay", "az", "mx", "my", "mz"],
           9: ["ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"],
           10: ["t", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz"]}
#: Gyro units a header may state in brackets: canonical text -> units recorded.
GYRO_UNITS = {"rad/s": "rad/s", "rads": "rad/s", "rad/sec": "rad/s", "deg/s": "deg/s", "dps": "deg/s",
              "°/s": "deg/s", "degs": "deg/s", "deg/sec": "deg/s"}
#: Magnetometer and accelerometer units a header may state in brackets (lower case; "[G]" on a
#: magnetometer column is Gauss, "[g]" on an accelerometer column is g).
MAG_UNITS = {"g": "gauss", "gauss": "gauss", "ut": "ut", "µt": "ut", "μt": "ut", "microtesla": "ut",
             "nt": "nt", "nanotesla": "nt", "mg": "mgauss", "mgauss": "mgauss", "milligauss": "mgauss",
             "t": "tesla", "tesla": "tesla"}
ACCEL_UNITS = {"g": "g", "m/s^2": "m/s2", "m/s2": "m/s2", "m/s²": "m/s2", "ms^-2": "m/s2", "ms-2": "m/s2",
               "m/s/s": "m/s2"}
#: At most this many names are listed in a message (a header can have 300 000).
MAX_LISTED = 12


def canonical(name: str) -> str:
    """Header cell to its lookup form: ``'Acc_X [m/s^2]'`` -> ``'accx'``."""
    n = re.sub(r"[\(\[\{].*?[\)\]\}]", "", name.strip().strip('"').strip("'")).lower()
    return re.sub(r"[^a-z0-9]", "", n)


def bracket_unit(name: str) -> str | None:
    """The unit in brackets in a header cell (``'gx [deg/s]'`` -> ``'deg/s'``), lower case."""
    m = re.search(r"[\(\[\{]\s*(.*?)\s*[\)\]\}]", name)
    return m.group(1).lower().replace(" ", "") if m else None


def short_list(names, limit: int = MAX_LISTED) -> str:
    """``a, b, c … and 299 990 more``: a bounded listing for one-line messages."""
    names = [str(n).strip()[:40] for n in names]
    if len(names) <= limit:
        return ", ".join(names)
    return ", ".join(names[:limit]) + f" ... and {len(names) - limit} more"


class Columns:
    """Which column holds which quantity.

    Attributes
    ----------
    index : dict
        ``{"t"|"ax"|...|"gz": column number}``.
    t_scale : float
        Seconds per unit of the time column.
    names : dict
        ``{key: the file's own name}`` (for ``inspect``).
    gyro_units : str or None
        ``rad/s`` or ``deg/s`` when the gyro names say so.
    sample_column : str or None
        Name of a column of sample numbers (``sample``, ``index``) that was
        not taken as time.
    """

    def __init__(self, index, t_scale=1.0, names=None, gyro_units=None, sample_column=None,
                 mag_units=None, accel_units=None):
        self.index = dict(index)
        self.t_scale = float(t_scale)
        self.names = dict(names or {k: k for k in index})
        self.gyro_units = gyro_units
        self.sample_column = sample_column
        self.mag_units = mag_units
        self.accel_units = accel_units

    @property
    def has_gyro(self) -> bool:
        return all(k in self.index for k in GYRO)

    def needed(self) -> list[int]:
        """Column numbers that are read, in key order (t, accel, mag, gyro)."""
        keys = ["t"] if "t" in self.index else []
        keys += list(REQUIRED) + (list(GYRO) if self.has_gyro else [])
        return [self.index[k] for k in keys]


def from_names(path: str, names, where: str = "header") -> Columns:
    """Map column names onto quantities.

    Parameters
    ----------
    path : str
        File, for messages.
    names : sequence of str
        The file's column (or field, or variable) names, in order.
    where : str
        How the message names the names: ``header`` (``line 3: header``), ``fields``, ``columns``.
    """
    index, names_of, t_scale, seen = {}, {}, 1.0, {}
    sample_column = None
    for j, c in enumerate(names):
        c = str(c)
        key = canonical(c)
        if key in TIME_UNITS:
            q, scale = "t", TIME_UNITS[key]
        elif key in _LOOKUP:
            q, scale = _LOOKUP[key], None
        else:
            if key in SAMPLE_NUMBERS and sample_column is None:
                sample_column = c.strip()
            continue
        if q in index:
            raise UserError(f"{path}: {where} names {q} twice: column {seen[q] + 1} ({names_of[q]!r}) and "
                            f"column {j + 1} ({c.strip()[:40]!r}); rename or delete one of them")
        index[q], names_of[q], seen[q] = j, c.strip(), j
        if scale is not None:
            t_scale = scale
    missing = [k for k in REQUIRED if k not in index]
    if missing:
        raise UserError(f"{path}: {where} has no column for {', '.join(missing)} (found: {short_list(names)}); "
                        "name them ax,ay,az,mx,my,mz (aliases such as acc_x, AccX, mag_x, MagX also work)")
    partial = [k for k in GYRO if k in index]
    if partial and len(partial) < 3:
        raise UserError(f"{path}: {where} has a gyro column for {', '.join(partial)} but not for "
                        f"{', '.join(k for k in GYRO if k not in index)}; give all three or none")
    gyro_units = None
    if len(partial) == 3:
        gyro_units = _stated_units(names_of, GYRO, GYRO_UNITS)
    return Columns(index, t_scale, names_of, gyro_units, sample_column,
                   _stated_units(names_of, ("mx", "my", "mz"), MAG_UNITS),
                   _stated_units(names_of, ("ax", "ay", "az"), ACCEL_UNITS))


def _stated_units(names_of: dict, keys, table: dict) -> str | None:
    """The units all three columns state in brackets (``table`` value), else None."""
    units = {table.get(bracket_unit(names_of[k]) or "") for k in keys}
    return units.pop() if len(units) == 1 else None


def from_count(path: str, ncol: int, where: str) -> Columns:
    """Positional layout for a table without names (see :data:`LAYOUTS`)."""
    if ncol not in LAYOUTS:
        raise UserError(f"{path}: {where}{ncol} columns; give names such as t,ax,ay,az,mx,my,mz "
                        "(6, 7, 9 or 10 columns need none: ax..mz, t first, or with gx..gz between "
                        "the accelerometer and the magnetometer)")
    return Columns({k: j for j, k in enumerate(LAYOUTS[ncol])})


def first_finite(t: np.ndarray) -> float | None:
    """The first finite value of ``t``, or None."""
    if len(t) and np.isfinite(t[0]):
        return float(t[0])                 # the usual case, without a pass over the block
    k = np.flatnonzero(np.isfinite(t))
    return float(t[k[0]]) if k.size else None


def time_origin(path: str, t_scaled: np.ndarray) -> float:
    """Origin of ``t``: its first finite value (a NaN first row must not make every ``t`` NaN)."""
    t0 = first_finite(t_scaled)
    if t0 is None:
        raise UserError(f"{path}: the time column has no number in it (every value is empty or NaN); "
                        "fix the column, or delete it and give --rate HZ")
    return t0


def build(path: str, fmt: str, cols: Columns, data: dict, t0: float | None, rate_hz: float | None = None,
          row_offset: int = 0, info: dict | None = None) -> Recording:
    """A :class:`Recording` from column arrays.

    Parameters
    ----------
    path, fmt : str
        Source and format name.
    cols : Columns
        The mapping.
    data : dict
        ``{key: 1-D float array}`` for every key of ``cols.index``, or
        ``{"t": ..., "accel": (N, 3), "mag": (N, 3), "gyro": (N, 3)}``; the
        time column already in seconds (scaled).
    t0 : float or None
        Time origin, seconds (the whole file's; None when there is no time column).
    rate_hz : float, optional
        Sample rate for a file without a time column (``--rate``), Hz.
    row_offset : int
        Index of the first row in the file (chunks), for ``t`` from ``--rate``.
    info : dict, optional
        Extra reader notes.
    """
    stacked = "accel" in data          # (N, 3) arrays already, not columns
    n = len(data["accel"] if stacked else data["ax"])
    info = dict(info or {})
    info.setdefault("notes", [])
    info["columns"] = dict(cols.names)
    has_time = "t" in cols.index
    if has_time:
        # For ecompass.io.time_units: a bare name (scale 1) may hold ms or us, which the step between rows tells.
        info["time_column"], info["time_scale"] = cols.names["t"], cols.t_scale
        if rate_hz is not None:
            raise UserError(f"{path}: --rate {rate_hz:g}: the file has a time column "
                            f"({cols.names['t']!r}); drop --rate")
        t = data["t"] - t0
        info["t0_s"] = float(t0)     # the time column's origin (``t`` counts from it), as the logs' readers give it
    elif rate_hz is not None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise UserError(f"{path}: --rate {rate_hz}: give the sample rate in Hz, a positive number")
        t = (np.arange(n, dtype=float) + row_offset) / float(rate_hz)
        has_time = True
        info["notes"].append(f"time: none in the file; t = sample number / {rate_hz:g} Hz (--rate)")
    else:
        t = np.arange(n, dtype=float) + row_offset
        what = f"column {cols.sample_column!r} counts samples, not seconds, so " if cols.sample_column else ""
        info["notes"].append(f"time: {what}the file has no time column; t is the sample number "
                             "(give --rate HZ for seconds)")
    if stacked:
        accel, mag, gyro = data["accel"], data["mag"], data.get("gyro")
    else:
        accel = np.column_stack([data["ax"], data["ay"], data["az"]])
        mag = np.column_stack([data["mx"], data["my"], data["mz"]])
        gyro = np.column_stack([data["gx"], data["gy"], data["gz"]]) if cols.has_gyro else None
    conventions = {}
    if gyro is not None and cols.gyro_units:
        conventions["gyro_units"] = cols.gyro_units
        conventions["gyro_units_from"] = f"the header ({cols.names['gx']!r})"
    # Units the header states are the user's: normalise uses them, and says so where the data disagree.
    for key, first in (("mag_units", "mx"), ("accel_units", "ax")):
        if getattr(cols, key, None):
            conventions[key] = getattr(cols, key)
            conventions[key + "_from"] = f"the header ({cols.names[first]!r})"
    info["rows"] = n
    return Recording(t, accel, mag, gyro, source=path, format=fmt, conventions=conventions, info=info,
                     has_time=has_time)


def check_numeric(path: str, name: str, dtype, what: str = "field") -> None:
    """Refuse a column whose type is not a real number (strings, dates, complex, booleans, objects)."""
    dt = np.dtype(dtype) if not hasattr(dtype, "kind") else dtype
    kinds = {"U": "text", "S": "bytes", "O": "objects", "M": "dates", "m": "time spans", "c": "complex numbers",
             "b": "booleans", "V": "raw bytes"}
    if dt.kind in kinds:
        raise UserError(f"{path}: {what} {str(name)[:40]!r} holds {kinds[dt.kind]} ({dt}), not real numbers; "
                        "store it as integers or floats")
