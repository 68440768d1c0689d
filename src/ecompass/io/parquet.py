"""Parquet tables via pyarrow, read by row groups in bounded memory; only the columns used are read."""
from __future__ import annotations

import numpy as np

from ..errors import UserError
from ..recording import Recording
from . import columns as C


def _open(path: str):
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        # pre_buffer caches every column chunk read so far: a file read in chunks grew by a row group a chunk.
        pf = pq.ParquetFile(path, pre_buffer=False)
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


def _arrays(path: str, batch, cols: C.Columns) -> dict:
    """``{"t", "accel", "mag", "gyro"}`` float arrays of a batch or table, one copy per sensor."""
    groups = {"accel": ("ax", "ay", "az"), "mag": ("mx", "my", "mz")}
    if cols.has_gyro:
        groups["gyro"] = ("gx", "gy", "gz")
    out = {}
    for g, keys in groups.items():
        m = np.empty((batch.num_rows, 3))
        for j, k in enumerate(keys):
            m[:, j] = _to_float(batch.column(cols.index[k]))
        out[g] = m
    if "t" in cols.index:
        out["t"] = _to_float(batch.column(cols.index["t"]))
        if cols.t_scale != 1.0:
            out["t"] = out["t"] * cols.t_scale
    return out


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
        if rows is None:
            # No Arrow thread pool (it can abort the interpreter at exit; see io/text_table.py).
            batches = [pf.read(columns=[names[j] for j in used], use_threads=False)]
        else:
            batches = pf.iter_batches(batch_size=int(rows), columns=[names[j] for j in used], use_threads=False)
        for batch in batches:
            if batch.num_rows == 0:
                continue
            data = _arrays(path, batch, sub)
            if "t" in data and t0 is None:
                t0 = C.time_origin(path, data["t"])
            yield C.build(path, "parquet", sub, data, t0, rate, offset)
            offset += batch.num_rows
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
