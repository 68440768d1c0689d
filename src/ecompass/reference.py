"""A reference heading to compare with: a column of the data file, or another file.

``heading --reference SPEC`` where SPEC is

- ``COLUMN``: a column of the (CSV) data file itself, row for row;
- ``FILE`` or ``FILE:COLUMN``: a CSV with a ``t`` column (seconds, the data's
  time origin) and a heading column (default: the first of
  :data:`HEADING_COLUMNS` present), interpolated onto the data's times along
  the circle. Where the reference has a gap or does not reach, the
  reference is NaN.

Degrees, clockwise from north, as ``heading_deg``. CSV parsing is pyarrow's.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .errors import UserError

#: Heading columns looked for in a reference file, in order (BROAD's ``_truth.csv`` has ``heading_x_deg``).
HEADING_COLUMNS = ("heading_x_deg", "ref_heading_x_deg", "heading_deg")


@dataclass
class Reference:
    """A reference heading on the data's rows.

    Attributes
    ----------
    heading_deg : numpy.ndarray, shape (N,)
        Degrees in [0, 360); NaN where there is none.
    source : str
        ``FILE:COLUMN`` it came from.
    """

    heading_deg: np.ndarray
    source: str


def _read_columns(path: str, names: list | None, option: str) -> dict:
    try:
        from pyarrow import csv as pacsv
    except ImportError:
        raise UserError(f"{option}: reading a reference CSV needs pyarrow; pip install pyarrow") from None
    try:
        # No Arrow thread pool (it can abort the interpreter at exit; see io/text_table.py).
        table = pacsv.read_csv(path, read_options=pacsv.ReadOptions(use_threads=False),
                               convert_options=pacsv.ConvertOptions(include_columns=names))
    except FileNotFoundError:
        raise UserError(f"{option}: {path}: no such file") from None
    except Exception as e:      # pyarrow's errors name the column or row; keep the first line
        raise UserError(f"{option}: {path}: cannot read it as CSV: {str(e).splitlines()[0]}") from None
    out = {}
    for n in table.column_names:
        try:
            out[n] = np.asarray(table.column(n).to_numpy(zero_copy_only=False), float)
        except (TypeError, ValueError):
            raise UserError(f"{option}: {path}: column {n!r} is not numeric") from None
    return out


def _header(path: str, option: str) -> list:
    try:
        with open(path, encoding="utf-8", errors="replace") as f:
            line = f.readline(1 << 16)
    except OSError as e:
        raise UserError(f"{option}: {path}: {e.strerror}") from None
    return [c.strip() for c in line.strip().split(",")]


def circular_interp(t_new: np.ndarray, t: np.ndarray, deg: np.ndarray) -> np.ndarray:
    """Interpolate angles (degrees) along the circle; NaN where a neighbour is NaN or outside ``t``.

    Parameters
    ----------
    t_new : numpy.ndarray
        Seconds.
    t : numpy.ndarray
        Seconds, increasing.
    deg : numpy.ndarray
        Degrees.
    """
    ok = np.isfinite(deg) & np.isfinite(t)
    t, deg = t[ok], deg[ok]
    if t.size < 2:
        return np.full(len(t_new), np.nan)
    r = np.radians(deg)
    s = np.interp(t_new, t, np.sin(r))
    c = np.interp(t_new, t, np.cos(r))
    out = np.degrees(np.arctan2(s, c)) % 360.0
    # a gap in the reference (more than 3 of its own median steps) is not bridged
    step = float(np.median(np.diff(t)))
    k = np.clip(np.searchsorted(t, t_new), 1, t.size - 1)
    gap = (t[k] - t[k - 1]) > 3 * step
    out[gap | (t_new < t[0]) | (t_new > t[-1])] = np.nan
    return out


@dataclass
class ReferenceSource:
    """A checked ``--reference`` SPEC: where the reference heading comes from.

    Attributes
    ----------
    spec : str
        The SPEC as given.
    path : str
        The file read (the data file itself for a column of it).
    column : str
        The heading column, degrees.
    in_data : bool
        A column of the data file, row for row (else a file with a ``t`` column).
    t, deg : numpy.ndarray or None
        The reference file's times (s) and headings (degrees), read when checked.
    """

    spec: str
    path: str
    column: str
    in_data: bool
    t: np.ndarray | None = None
    deg: np.ndarray | None = None


def check_reference(spec: str, data_path: str) -> ReferenceSource:
    """Check a ``--reference`` SPEC before any work (see the module docstring for SPEC).

    A reference file is read here (it is small: one heading per row of the
    truth); a column of the data file is only looked up in its header, and
    read with the data's rows by :func:`load_reference`.

    Parameters
    ----------
    spec : str
        ``COLUMN``, ``FILE`` or ``FILE:COLUMN``.
    data_path : str
        The data file.

    Raises
    ------
    ecompass.errors.UserError
        One line naming the option, the file and the column.
    """
    option = f"--reference {spec}"
    path, col = spec, None
    if not os.path.exists(spec) and ":" in spec and os.path.exists(spec.rsplit(":", 1)[0]):
        path, col = spec.rsplit(":", 1)
    if not os.path.exists(path):
        # a column of the data file itself
        names = _header(data_path, option)
        if spec not in names:
            raise UserError(f"{option}: not a file, and {data_path} has no column {spec!r} (its columns: "
                            f"{', '.join(names[:20])}); give a column of the data file or FILE[:COLUMN]")
        return ReferenceSource(spec, data_path, spec, True)
    names = _header(path, option)
    if col is None:
        col = next((c for c in HEADING_COLUMNS if c in names), None)
        if col is None:
            raise UserError(f"{option}: {path} has none of the heading columns {', '.join(HEADING_COLUMNS)}; "
                            "name one as FILE:COLUMN")
    if col not in names or "t" not in names:
        missing = col if col not in names else "t"
        raise UserError(f"{option}: {path} has no column {missing!r} (its columns: {', '.join(names[:20])})")
    d = _read_columns(path, ["t", col], option)
    return ReferenceSource(spec, path, col, False, d["t"], d[col])


def load_reference(spec, data_path: str, t: np.ndarray) -> Reference:
    """The reference heading for the data's rows.

    Parameters
    ----------
    spec : str or ReferenceSource
        The SPEC (checked here) or the result of :func:`check_reference`.
    data_path : str
        The data file.
    t : numpy.ndarray, shape (N,)
        The data's times, seconds.
    """
    src = spec if isinstance(spec, ReferenceSource) else check_reference(spec, data_path)
    if src.in_data:
        option = f"--reference {src.spec}"
        v = _read_columns(src.path, [src.column], option)[src.column]
        if len(v) != len(t):
            raise UserError(f"{option}: {src.path} column {src.column!r} has {len(v)} values for {len(t)} rows "
                            "read; give the reference as a file with a t column instead")
        return Reference(np.where(np.isfinite(v), v % 360.0, np.nan), f"{src.path}:{src.column}")
    return Reference(circular_interp(np.asarray(t, float), src.t, src.deg), f"{src.path}:{src.column}")
