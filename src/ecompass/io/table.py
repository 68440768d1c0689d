"""Tables: CSV, TSV, whitespace-separated text, ``.npy`` and ``.parquet``.

Headers are matched case-insensitively, ignoring ``_``, ``-``, spaces and a
trailing unit in brackets, against the aliases below. A file without a
header must have 6 columns (``ax ay az mx my mz``, the note's order) or 7
(``t`` first).
"""
from __future__ import annotations

import re

import numpy as np

from ..errors import UserError
from ..recording import Recording

_AXES = "xyz"
ALIASES = {"t": ["t", "time", "times", "timestamp", "ts", "sec", "seconds", "times", "timesec"]}
for _i, _a in enumerate(_AXES):
    ALIASES["a" + _a] = [p + _a for p in ("a", "acc", "accel", "accelerometer", "acceleration", "lin")]
    ALIASES["m" + _a] = [p + _a for p in ("m", "mag", "magn", "magnetometer", "magnetic", "b", "field")]
    ALIASES["g" + _a] = [p + _a for p in ("g", "gyr", "gyro", "gyroscope", "w", "omega", "rate")]
#: Time columns in other units: name -> seconds per unit.
TIME_UNITS = {"tms": 1e-3, "timems": 1e-3, "timestampms": 1e-3, "tus": 1e-6, "timeus": 1e-6,
              "timestampus": 1e-6, "tns": 1e-9, "timens": 1e-9, "timestampns": 1e-9}
_LOOKUP = {alias: key for key, names in ALIASES.items() for alias in names}


def canonical(name: str) -> str:
    """Header cell to its lookup form: ``'Acc_X [m/s^2]'`` -> ``'accx'``."""
    n = re.sub(r"[\(\[\{].*?[\)\]\}]", "", name.strip().strip('"').strip("'")).lower()
    return re.sub(r"[^a-z0-9]", "", n)


def _split_fn(header_line: str):
    for delim in ("\t", ",", ";"):
        if delim in header_line:
            return delim, (lambda s, d=delim: s.split(d))
    return None, (lambda s: s.split())


def _to_float(cell: str) -> float:
    return float(cell.strip().strip('"'))


def read_text_table(path: str) -> Recording:
    """Read a delimited text file (comma, tab, semicolon or whitespace)."""
    try:
        with open(path, encoding="utf-8-sig", errors="strict") as f:
            lines = f.read().splitlines()
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file (it is not UTF-8); give a CSV, ULog, DataFlash or bag file") from None
    except OSError as e:
        raise UserError(f"{path}: cannot read ({e.strerror})") from None
    body = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise UserError(f"{path}: the file has no data rows")
    first_no, first = body[0]
    delim, split = _split_fn(first)
    cells = split(first)
    try:
        [_to_float(c) for c in cells]
        has_header = False
    except ValueError:
        has_header = True
    columns = {}
    t_scale = 1.0
    if has_header:
        for j, c in enumerate(cells):
            key = canonical(c)
            if key in TIME_UNITS and "t" not in columns:
                columns["t"] = j
                t_scale = TIME_UNITS[key]
            elif key in _LOOKUP and _LOOKUP[key] not in columns:
                columns[_LOOKUP[key]] = j
        missing = [k for k in ("ax", "ay", "az", "mx", "my", "mz") if k not in columns]
        if missing:
            raise UserError(
                f"{path}: line {first_no}: header has no column for {', '.join(missing)} "
                f"(found: {', '.join(c.strip() for c in cells)}); name them ax,ay,az,mx,my,mz "
                "(aliases such as acc_x, AccX, mag_x, MagX also work)")
        rows = body[1:]
        ncol = len(cells)
    else:
        ncol = len(cells)
        if ncol == 6:
            columns = {k: j for j, k in enumerate(["ax", "ay", "az", "mx", "my", "mz"])}
        elif ncol == 7:
            columns = {k: j for j, k in enumerate(["t", "ax", "ay", "az", "mx", "my", "mz"])}
        else:
            raise UserError(f"{path}: line {first_no}: no header and {ncol} columns; add a header line "
                            "such as t,ax,ay,az,mx,my,mz (6 or 7 columns need none)")
        rows = body
    if not rows:
        raise UserError(f"{path}: the file has a header but no data rows")
    data = _parse_rows(path, rows, split, ncol, delim)
    n = len(data)
    if "t" in columns:
        t = data[:, columns["t"]] * t_scale
        has_time = True
    else:
        t = np.arange(n, dtype=float)
        has_time = False
    accel = data[:, [columns["ax"], columns["ay"], columns["az"]]]
    mag = data[:, [columns["mx"], columns["my"], columns["mz"]]]
    gyro = None
    if all(k in columns for k in ("gx", "gy", "gz")):
        gyro = data[:, [columns["gx"], columns["gy"], columns["gz"]]]
    if has_time:
        t0 = t[np.isfinite(t)]
        if t0.size:
            t = t - t0[0]
    return Recording(t, accel, mag, gyro, source=path, format="csv", conventions={},
                     info={"rows": n, "columns": {k: (cells[j].strip() if has_header else k)
                                                  for k, j in columns.items()}},
                     has_time=has_time)


def _parse_rows(path, rows, split, ncol, delim):
    """Parse rows to floats; any bad row is a one-line error with its line number."""
    text = "\n".join(ln for _, ln in rows)
    try:
        # Fast path; falls back to the checking loop for exact error positions.
        from io import StringIO

        data = np.loadtxt(StringIO(text), delimiter=delim, ndmin=2, dtype=float)
        if data.shape[1] == ncol:
            return data
    except ValueError:
        pass
    out = np.empty((len(rows), ncol))
    for k, (lineno, ln) in enumerate(rows):
        cells = split(ln)
        if len(cells) != ncol:
            raise UserError(f"{path}: line {lineno}: expected {ncol} fields, found {len(cells)}; "
                            "fix or delete that row")
        for j, c in enumerate(cells):
            try:
                out[k, j] = _to_float(c) if c.strip() else np.nan
            except ValueError:
                raise UserError(f"{path}: line {lineno}: field {j + 1} is {c.strip()!r}, not a number; "
                                "fix or delete that row") from None
    return out


def _from_matrix(path: str, arr: np.ndarray, fmt: str, names=None) -> Recording:
    arr = np.asarray(arr, float)
    if names is not None:
        cols = {}
        for j, c in enumerate(names):
            key = canonical(str(c))
            if key in _LOOKUP and _LOOKUP[key] not in cols:
                cols[_LOOKUP[key]] = j
        missing = [k for k in ("ax", "ay", "az", "mx", "my", "mz") if k not in cols]
        if missing:
            raise UserError(f"{path}: no column for {', '.join(missing)} (found: {', '.join(map(str, names))}); "
                            "name them ax,ay,az,mx,my,mz")
    elif arr.ndim == 2 and arr.shape[1] in (6, 7):
        order = ["ax", "ay", "az", "mx", "my", "mz"] if arr.shape[1] == 6 else \
            ["t", "ax", "ay", "az", "mx", "my", "mz"]
        cols = {k: j for j, k in enumerate(order)}
    else:
        raise UserError(f"{path}: array of shape {arr.shape}; expected N x 6 (ax ay az mx my mz) "
                        "or N x 7 (t first)")
    has_time = "t" in cols
    t = arr[:, cols["t"]] - arr[0, cols["t"]] if has_time else np.arange(len(arr), dtype=float)
    gyro = arr[:, [cols["gx"], cols["gy"], cols["gz"]]] if all(k in cols for k in ("gx", "gy", "gz")) else None
    return Recording(t, arr[:, [cols["ax"], cols["ay"], cols["az"]]], arr[:, [cols["mx"], cols["my"], cols["mz"]]],
                     gyro, source=path, format=fmt, info={"rows": len(arr)}, has_time=has_time)


def read_npy(path: str) -> Recording:
    """Read an ``.npy`` array (N x 6 or N x 7) or a structured array with named fields."""
    try:
        arr = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise UserError(f"{path}: not a readable .npy file ({e}); save it with numpy.save") from None
    if arr.dtype.names:
        names = list(arr.dtype.names)
        return _from_matrix(path, np.column_stack([arr[n] for n in names]), "npy", names)
    if arr.ndim != 2:
        raise UserError(f"{path}: array of shape {arr.shape}; expected N x 6 or N x 7")
    return _from_matrix(path, arr, "npy")


def read_parquet(path: str) -> Recording:
    """Read a Parquet table (needs the ``parquet`` extra, pyarrow)."""
    try:
        import pyarrow.parquet as pq
    except ImportError:
        raise UserError(f"{path}: reading Parquet needs pyarrow; pip install 'ecompass[parquet]'") from None
    try:
        table = pq.read_table(path)
    except Exception as e:  # pyarrow raises many types for corrupt files
        raise UserError(f"{path}: not a readable Parquet file ({type(e).__name__}: {e})") from None
    names = table.column_names
    try:
        arr = np.column_stack([table.column(n).to_numpy().astype(float) for n in names])
    except (ValueError, TypeError):
        raise UserError(f"{path}: Parquet columns must all be numeric") from None
    return _from_matrix(path, arr, "parquet", names)
