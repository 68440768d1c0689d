"""A gyro kept in its own table beside the data file (BROAD's ``<name>_gyr.csv``).

The sidecar holds the same rows as the data file: a header with
``gx, gy, gz`` (aliases as for the main table) and optionally ``t``.
"""
from __future__ import annotations

import os

import numpy as np

from ..errors import UserError
from .columns import _LOOKUP, TIME_UNITS, canonical

SIDECAR_SUFFIXES = ("_gyr", "_gyro")


def find_sidecar(path: str) -> str | None:
    """The ``<stem>_gyr.<ext>`` (or ``_gyro``) file next to ``path``, if there is one."""
    stem, ext = os.path.splitext(path)
    for suffix in SIDECAR_SUFFIXES:
        cand = stem + suffix + (ext or ".csv")
        if os.path.isfile(cand):
            return cand
    return None


def read_gyro_sidecar(path: str, t_data: np.ndarray | None = None, has_time: bool = True,
                      time_unit: tuple[str, float] | None = None, t0_data: float | None = None,
                      notes: list | None = None):
    """Read a gyro sidecar table and check it lines up with the data rows.

    Parameters
    ----------
    path : str
        CSV/TSV file with a header naming ``gx, gy, gz`` (and ``t``).
    t_data : numpy.ndarray, shape (N,), optional
        Times of the data rows, seconds from the first row.
    has_time : bool
        Whether ``t_data`` came from the data file.
    time_unit : (str, float), optional
        The unit the data's bare time column was read in and its seconds per unit (``("ms", 1e-3)``):
        a bare ``t`` in the sidecar is read in the same unit (one logger wrote both). A sidecar column
        whose name states a unit (``t_ms``) is read in that one.
    t0_data : float, optional
        The data file's first time on its own clock, seconds (``Recording.info["t0_s"]``).
    notes : list, optional
        Gets a note when the sidecar's ``t`` starts apart from the data's (its rows are still paired
        one to one, on the data's clock: the note says so, with the offset).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        The gyro, in the file's units and axes.
    """
    try:
        from .arrow import load_pyarrow

        load_pyarrow()
        import pyarrow.csv as pacsv
    except ImportError:
        raise UserError(f"--gyro {path}: reading a gyro table needs pyarrow; pip install 'ecompass[fusion]'") from None
    if not os.path.isfile(path):
        raise UserError(f"--gyro {path}: no such file")
    delim = "\t" if path.lower().endswith(".tsv") else ","
    try:
        # No Arrow thread pool (it can abort the interpreter at exit; see io/text_table.py).
        table = pacsv.read_csv(path, read_options=pacsv.ReadOptions(use_threads=False),
                               parse_options=pacsv.ParseOptions(delimiter=delim))
    except Exception as e:  # pyarrow raises ArrowInvalid with the row in the text
        raise UserError(f"--gyro {path}: not a readable table ({str(e).splitlines()[0]}); "
                        "give a CSV with a header such as t,gx,gy,gz") from None
    cols, t_scale = {}, None
    for name in table.column_names:
        c = canonical(name)
        key = "t" if c in TIME_UNITS else _LOOKUP.get(c)
        if key in ("t", "gx", "gy", "gz") and key not in cols:
            cols[key] = name
            if key == "t":
                t_scale = TIME_UNITS.get(c)
    missing = [k for k in ("gx", "gy", "gz") if k not in cols]
    if missing:
        raise UserError(f"--gyro {path}: header has no column for {', '.join(missing)} "
                        f"(found: {', '.join(table.column_names)}); name them gx,gy,gz")
    try:
        gyro = np.column_stack([table.column(cols[k]).to_numpy(zero_copy_only=False).astype(float)
                                for k in ("gx", "gy", "gz")])
    except (TypeError, ValueError):
        raise UserError(f"--gyro {path}: the gx, gy, gz columns must be numbers") from None
    if t_data is not None:
        n = len(t_data)
        if len(gyro) != n:
            raise UserError(f"--gyro {path}: {len(gyro)} rows, but the data file has {n}; "
                            "a gyro table must hold the same rows as the data")
        if "t" in cols and has_time:
            unit, per = time_unit or ("s", 1.0)
            if t_scale is not None:
                unit, per = f"its name's unit ({cols['t']!r})", t_scale
            tg = table.column(cols["t"]).to_numpy(zero_copy_only=False).astype(float) * per
            tg0 = tg[np.isfinite(tg)][0]
            tg = tg - tg0
            step = np.median(np.diff(t_data)) if n > 1 else 0.0
            worst = np.nanmax(np.abs(tg - t_data)) if n else 0.0
            if worst > max(0.5 * step, 1e-6):
                k = int(np.nanargmax(np.abs(tg - t_data)))
                raise UserError(f"--gyro {path}: row {k + 2}: t = {tg[k]:.6f} s (read as {unit}), but the data "
                                f"row has {t_data[k]:.6f} s; the two files disagree on time"
                                + _unit_hint(tg, t_data) + ", give the matching gyro table")
            if t0_data is not None and notes is not None and abs(tg0 - t0_data) > max(0.5 * step, 1e-6):
                notes.append(_clock_note(path, tg0, t0_data, unit))
    return gyro


def _clock_note(path: str, tg0: float, t0: float, unit: str) -> str:
    """The note on a sidecar whose times step with the data's but start ``tg0 - t0`` seconds apart.

    Both tables count from their own first row, so the rows are paired one to one and the data file's
    times are used: right when the two were stamped by two clocks (a logger's own), wrong when one clock
    stamped both and the gyro's rows really are that much later. The rotation tells which (the gyro-axes
    check, the time-offset estimate and the shifted-rows refusal of :mod:`ecompass.gyro_conventions`).
    """
    return (f"--gyro {path}: its t column starts {tg0 - t0:+.3f} s from the data file's ({tg0:.3f} s against "
            f"{t0:.3f} s, read as {unit}) and steps with it row by row, so the rows are paired one to one on the "
            f"data file's times and that offset is dropped; if one clock stamped both, the gyro's rows are "
            f"{abs(tg0 - t0):.3f} s {'later' if tg0 > t0 else 'earlier'} than the data's, and the gyro checks below "
            "(its axes, its time offset) refuse a gyro that does not turn with the data")


def _unit_hint(tg: np.ndarray, t_data: np.ndarray) -> str:
    """When the sidecar's times are the data's times a power of 1000 apart: the two were read in different units."""
    with np.errstate(invalid="ignore", divide="ignore"):
        r = tg / t_data
    r = r[np.isfinite(r) & (t_data > 0)]
    if not r.size or not np.all(r > 0):
        return ""
    k = np.log(np.median(r)) / np.log(1000.0)
    if abs(k - round(k)) > 0.01 or round(k) == 0 or np.ptp(np.log(r)) > 0.01:
        return ""
    return (f" by a factor of {np.median(r):.4g} throughout (one is in s, ms, us or ns and the other in another): "
            "give the unit in both headers (t_ms, t_us), or the --time-units that fits the data file")
