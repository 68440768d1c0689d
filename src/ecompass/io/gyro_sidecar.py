"""A gyro kept in its own table beside the data file (BROAD's ``<name>_gyr.csv``).

The sidecar holds the same rows as the data file: a header with
``gx, gy, gz`` (aliases as for the main table) and optionally ``t``.
"""
from __future__ import annotations

import os

import numpy as np

from ..errors import UserError
from .columns import _LOOKUP, canonical

SIDECAR_SUFFIXES = ("_gyr", "_gyro")


def find_sidecar(path: str) -> str | None:
    """The ``<stem>_gyr.<ext>`` (or ``_gyro``) file next to ``path``, if there is one."""
    stem, ext = os.path.splitext(path)
    for suffix in SIDECAR_SUFFIXES:
        cand = stem + suffix + (ext or ".csv")
        if os.path.isfile(cand):
            return cand
    return None


def read_gyro_sidecar(path: str, t_data: np.ndarray | None = None, has_time: bool = True):
    """Read a gyro sidecar table and check it lines up with the data rows.

    Parameters
    ----------
    path : str
        CSV/TSV file with a header naming ``gx, gy, gz`` (and ``t``).
    t_data : numpy.ndarray, shape (N,), optional
        Times of the data rows, seconds from the first row.
    has_time : bool
        Whether ``t_data`` came from the data file.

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
    cols = {}
    for name in table.column_names:
        key = _LOOKUP.get(canonical(name))
        if key in ("t", "gx", "gy", "gz") and key not in cols:
            cols[key] = name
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
            tg = table.column(cols["t"]).to_numpy(zero_copy_only=False).astype(float)
            tg = tg - tg[np.isfinite(tg)][0]
            step = np.median(np.diff(t_data)) if n > 1 else 0.0
            worst = np.nanmax(np.abs(tg - t_data)) if n else 0.0
            if worst > max(0.5 * step, 1e-6):
                k = int(np.nanargmax(np.abs(tg - t_data)))
                raise UserError(f"--gyro {path}: row {k + 2}: t = {tg[k]:.6f} s, but the data row has "
                                f"{t_data[k]:.6f} s; the two files disagree on time, give the matching gyro table")
    return gyro
