"""Chunked reading: a huge file as a sequence of :class:`Recording` pieces in bounded memory.

``iter_chunks(path, rows=N)`` yields Recordings of at most ``N`` rows. For
text tables, ``.npy`` and Parquet the file is streamed (memory: one block
of the file plus one chunk of arrays); the other formats (logs, MATLAB) are
read whole and then cut, because their libraries load whole files.

Every chunk's ``t`` is on the whole file's origin, and its
``info['row_offset']`` says where it starts, so that
``concat(iter_chunks(path, rows=...))`` equals ``read(path)`` exactly, for
any ``rows``.
"""
from __future__ import annotations

import os

import numpy as np

from ..errors import UserError
from ..recording import Recording

#: Default rows per chunk: 1e6 rows of 9 axes is about 80 MB of float64.
DEFAULT_ROWS = 1_000_000


def iter_chunks(path: str, rows: int = DEFAULT_ROWS, **options):
    """Read any supported file as Recordings of at most ``rows`` rows.

    Parameters
    ----------
    path : str
        Data file (any format :func:`ecompass.io.read` takes).
    rows : int
        Rows per chunk (the last one may be shorter), at least 1.
    **options
        Reader options, as for :func:`ecompass.io.read` (``rate``, ``instance`` ...).

    Yields
    ------
    Recording
        Consecutive rows; ``info['row_offset']`` is the index of the
        chunk's first row in the file and ``info['chunk']`` its number.
    """
    from . import choose
    from .time_units import resolve_chunks

    rows = int(rows)
    if rows < 1:
        raise UserError(f"{path}: rows per chunk must be at least 1 (got {rows})")
    mod_name, fn_name = choose(path)
    given = options.pop("time_units", None)
    if mod_name in ("text_table", "npy", "parquet"):
        # Streamed: the first chunk decides the units of a bare time column for the whole file.
        gen = resolve_chunks(_streamed(path, mod_name, rows, options), given)
    else:
        from . import read
        gen = _cut(read(path, time_units=given, **options), rows)
    offset = 0
    for k, rec in enumerate(gen):
        rec.info["row_offset"] = offset
        rec.info["chunk"] = k
        offset += len(rec)
        yield rec


def _streamed(path: str, mod_name: str, rows: int, options: dict):
    """The chunks of a text table, ``.npy`` or Parquet file, read block by block."""
    if mod_name == "text_table":
        from .text_table import iter_text_table
        return iter_text_table(path, rows=rows, **options)
    if mod_name == "npy":
        from .npy import iter_npy
        return iter_npy(path, rows=rows, **options)
    from .parquet import iter_parquet
    return iter_parquet(path, rows=rows, **options)


def _cut(rec: Recording, rows: int):
    for a in range(0, max(len(rec), 1), rows):
        part = rec.subset(slice(a, a + rows))
        part.info = dict(rec.info)
        yield part


def concat(chunks) -> Recording:
    """One Recording from consecutive chunks (the whole-file result).

    Parameters
    ----------
    chunks : iterable of Recording
        From the same file, in order.
    """
    parts = list(chunks)
    if not parts:
        raise UserError("no data rows")
    if len(parts) == 1:
        rec = parts[0]
    else:
        first = parts[0]
        gyro = None if first.gyro is None else np.concatenate([p.gyro for p in parts])
        rec = Recording(np.concatenate([p.t for p in parts]), np.concatenate([p.accel for p in parts]),
                        np.concatenate([p.mag for p in parts]), gyro, first.source, first.format,
                        dict(first.conventions), dict(first.info), first.has_time, first.imu)
    rec.info["rows"] = len(rec)
    rec.info.pop("row_offset", None)
    rec.info.pop("chunk", None)
    return rec


def size_of(path: str) -> int | None:
    """File size in bytes (None for special files)."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_size if os.path.isfile(path) else None
