"""Parquet tables via pyarrow, read in small batches in bounded memory; only the columns used are read.

Whatever the chunk asked for (a whole file, or 10^6 rows), pyarrow decodes
:data:`BATCH_ROWS` rows at a time from a buffered stream, and each batch is
copied into the chunk's own arrays: Arrow's memory stays at a few MB instead
of a decoded row group (and its page buffers) beside the arrays.
"""
from __future__ import annotations

import numpy as np

from ..errors import UserError
from ..recording import Recording
from . import columns as C


#: Rows pyarrow decodes at a time (each batch is copied into the chunk's arrays, then dropped).
BATCH_ROWS = 1 << 16
#: Read buffer of a column chunk, bytes.
BUFFER_BYTES = 1 << 20


def _open(path: str):
    from .arrow import load_pyarrow

    pa = load_pyarrow()
    import pyarrow.parquet as pq

    try:
        # pre_buffer caches every column chunk read so far: a file read in chunks grew by a row group a chunk.
        # buffer_size: column chunks are read through a 1 MB buffer, not whole (10^6 rows: 136 -> 32 MB of Arrow).
        pf = pq.ParquetFile(path, pre_buffer=False, buffer_size=BUFFER_BYTES)
    except OSError as e:
        if getattr(e, "strerror", None):
            raise UserError(f"{path}: cannot read ({e.strerror})") from None
        raise UserError(f"{path}: not a readable Parquet file ({str(e).splitlines()[0][:100]})") from None
    except Exception as e:  # pyarrow raises ArrowInvalid and others for corrupt files
        raise UserError(f"{path}: not a readable Parquet file ({type(e).__name__}: "
                        f"{str(e).splitlines()[0][:100]})") from None
    schema = pf.schema_arrow
    names = list(schema.names)
    cols = C.from_names(path, names, "columns")
    for k, j in cols.index.items():
        typ = schema.field(j).type
        if not (pa.types.is_integer(typ) or pa.types.is_floating(typ)):
            raise UserError(f"{path}: column {names[j][:40]!r} is of type {typ}, not real numbers; "
                            "store it as integers or floats")
    if pf.metadata.num_rows == 0:
        raise UserError(f"{path}: the table has 0 rows; there is nothing to read")
    return pf, cols


_GROUPS = {"accel": ("ax", "ay", "az"), "mag": ("mx", "my", "mz"), "gyro": ("gx", "gy", "gz")}


def _empty(n: int, cols: C.Columns) -> dict:
    """The arrays of one chunk of ``n`` rows: ``t`` (n,), ``accel``/``mag``/``gyro`` (n, 3)."""
    out = {g: np.empty((n, 3)) for g in _GROUPS if g != "gyro" or cols.has_gyro}
    if "t" in cols.index:
        out["t"] = np.empty(n)
    return out


def _fill(out: dict, at: int, batch, cols: C.Columns) -> None:
    """Copy a batch's columns (as float64, nulls as NaN, time in seconds) into ``out`` from row ``at``."""
    k = batch.num_rows
    for g, keys in _GROUPS.items():
        if g in out:
            for j, key in enumerate(keys):
                out[g][at:at + k, j] = _to_float(batch.column(cols.index[key]))
    if "t" in out:
        t = _to_float(batch.column(cols.index["t"]))
        out["t"][at:at + k] = t * cols.t_scale if cols.t_scale != 1.0 else t


def _chunks(batches, cols: C.Columns, size: int, total: int):
    """Chunks of ``size`` rows (the last one what is left of ``total``) filled from ``batches``."""
    out, have, n, left = None, 0, 0, total
    for batch in batches:
        a, k = 0, batch.num_rows
        while a < k:
            if out is None:
                # The file's row count sizes the arrays; a file holding more rows than it says gets more chunks.
                n = min(size, left) if left > 0 else size
                out, have = _empty(n, cols), 0
            take = min(n - have, k - a)
            _fill(out, have, batch.slice(a, take), cols)
            have += take
            a += take
            if have == n:
                yield out
                left -= n
                out = None
    if out is not None and have:
        yield {key: v[:have] for key, v in out.items()}


def _to_float(col) -> np.ndarray:
    """An integer or float pyarrow column as float64 numpy, nulls as NaN (no pandas detour)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    col = pc.cast(col, pa.float64())
    if col.null_count:
        col = pc.fill_null(col, np.nan)
    parts = [c.to_numpy(zero_copy_only=False) for c in getattr(col, "chunks", [col])]
    return np.concatenate(parts) if len(parts) != 1 else parts[0]


def iter_parquet(path: str, rows: int | None = None, rate: float | None = None, **_ignored):
    """Parquet as :class:`Recording` chunks of at most ``rows`` rows (see :func:`ecompass.io.iter_chunks`)."""
    pf, cols = _open(path)
    used = sorted(set(cols.index.values()))
    names = pf.schema_arrow.names
    # Columns by position (a Parquet file may repeat a name); re-index onto the batch's columns.
    sub = C.Columns({k: used.index(j) for k, j in cols.index.items()}, cols.t_scale, cols.names,
                    cols.gyro_units, cols.sample_column)
    t0 = None
    try:
        if "t" in cols.index and rows is not None:          # chunks: the origin before the first chunk
            for batch in pf.iter_batches(batch_size=1 << 20, columns=[names[cols.index["t"]]], use_threads=False):
                t0 = C.first_finite(_to_float(batch.column(0)) * cols.t_scale)
                if t0 is not None:
                    break
            if t0 is None:
                C.time_origin(path, np.array([np.nan]))
        offset = 0
        total = pf.metadata.num_rows
        # No Arrow thread pool (it can abort the interpreter at exit; see io/text_table.py).
        batches = pf.iter_batches(batch_size=BATCH_ROWS, columns=[names[j] for j in used], use_threads=False)
        for data in _chunks(batches, sub, total if rows is None else int(rows), total):
            if "t" in data and t0 is None:
                t0 = C.time_origin(path, data["t"])
            yield C.build(path, "parquet", sub, data, t0, rate, offset)
            offset += len(data["accel"])
    except UserError:
        raise
    except Exception as e:  # corrupt pages show up only while reading
        raise UserError(f"{path}: cannot read the Parquet data ({type(e).__name__}: "
                        f"{str(e).splitlines()[0][:100]}); the file is corrupt") from None


def read_parquet(path: str, rate: float | None = None, **_ignored) -> Recording:
    """Read a Parquet table.

    Parameters
    ----------
    path : str
        ``.parquet`` file.
    rate : float, optional
        Sample rate, Hz, for a table without a time column.
    """
    from .chunks import concat

    return concat(iter_parquet(path, None, rate))
