"""NumPy ``.npy`` arrays: a plain N x 6/7/9/10 array, or a structured array with named fields.

The header is checked against the file size before anything is allocated
(a header may claim 10^12 rows), the array is memory-mapped, and only the
columns used are converted to float, chunk by chunk.
"""
from __future__ import annotations

import os

import numpy as np

from ..errors import UserError
from ..recording import Recording
from . import columns as C

_ZIP = b"PK\x03\x04"


def _header(path: str):
    """``(shape, fortran_order, dtype, data offset)`` of an ``.npy`` file, checked against its size."""
    fmt = np.lib.format
    try:
        with open(path, "rb") as f:
            head = f.read(6)
            if head.startswith(_ZIP):
                raise UserError(f"{path}: is an .npz archive (a zip of arrays), not an .npy array; save one array "
                                "with numpy.save, or rename the file to .npz")
            if head != b"\x93NUMPY":
                raise UserError(f"{path}: not an .npy file (no NumPy header); save it with numpy.save")
            f.seek(0)
            version = fmt.read_magic(f)
            if version == (1, 0):
                shape, fortran, dtype = fmt.read_array_header_1_0(f)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = fmt.read_array_header_2_0(f)
            else:
                raise ValueError(f"version {version}")
            start = f.tell()
    except UserError:
        raise
    except OSError as e:
        raise UserError(f"{path}: cannot read ({e.strerror})") from None
    except Exception as e:  # numpy raises ValueError/SyntaxError on a bad header
        raise UserError(f"{path}: not a readable .npy file (bad header: {str(e).splitlines()[0][:100]}); "
                        "save it with numpy.save") from None
    if dtype.hasobject:
        raise UserError(f"{path}: the array holds Python objects; save real numbers (ecompass never unpickles)")
    need = int(np.prod(shape, dtype=object)) * dtype.itemsize
    have = os.path.getsize(path) - start
    if need != have:
        rows = shape[0] if shape else 1
        raise UserError(f"{path}: the header claims shape {shape} ({need} bytes of data, {rows} rows) but the file "
                        f"holds {have} bytes after it; the file is cut or the header is wrong")
    return shape, fortran, dtype, start


def _open(path: str):
    """The mapped array and its column mapping."""
    shape, fortran, dtype, start = _header(path)
    if dtype.names:
        for n in dtype.names:
            sub = dtype.fields[n][0]
            if sub.shape:
                raise UserError(f"{path}: field {n!r} holds {sub.shape} values per row; give one field per axis "
                                "(ax, ay, az, mx, my, mz)")
        if len(shape) != 1:
            raise UserError(f"{path}: a structured array of shape {shape}; expected one record per row (N,)")
        cols = C.from_names(path, dtype.names, "fields")
        for k, j in cols.index.items():
            C.check_numeric(path, dtype.names[j], dtype.fields[dtype.names[j]][0])
    else:
        C.check_numeric(path, "the array", dtype, what="")
        if len(shape) != 2 or shape[1] not in C.LAYOUTS:
            raise UserError(f"{path}: array of shape {shape}; expected N x 6 (ax ay az mx my mz), N x 7 (t first), "
                            "N x 9 or N x 10 (with gx gy gz after the accelerometer)")
        cols = C.from_count(path, shape[1], f"array of shape {shape}: ")          # checked above
    if shape[0] == 0:
        raise UserError(f"{path}: the array has 0 rows; there is nothing to read")
    if int(np.prod(shape)) == 0:
        arr = np.empty(shape, dtype)
    else:
        arr = np.memmap(path, dtype=dtype, mode="r", offset=start, shape=shape, order="F" if fortran else "C")
    return arr, cols


def _columns(arr, cols: C.Columns, a: int, b: int) -> dict:
    """Rows ``a:b`` as ``{"t", "accel", "mag", "gyro"}`` float arrays: one read of the rows, one copy per sensor."""
    block = arr[a:b]
    out = {}
    groups = {"accel": ("ax", "ay", "az"), "mag": ("mx", "my", "mz")}
    if cols.has_gyro:
        groups["gyro"] = ("gx", "gy", "gz")
    if arr.dtype.names:
        names = arr.dtype.names
        for g, keys in groups.items():
            m = np.empty((len(block), 3))
            for j, k in enumerate(keys):
                m[:, j] = block[names[cols.index[k]]]
            out[g] = m
        if "t" in cols.index:
            out["t"] = np.array(block[names[cols.index["t"]]], dtype=float)
    else:
        block = np.asarray(block)                 # sequential read of whole rows
        for g, keys in groups.items():
            out[g] = block[:, [cols.index[k] for k in keys]].astype(float, copy=False)
        if "t" in cols.index:
            out["t"] = block[:, cols.index["t"]].astype(float)
    if "t" in out and cols.t_scale != 1.0:
        out["t"] = out["t"] * cols.t_scale
    return out


def _first_time(arr, cols: C.Columns) -> float | None:
    """The first finite time (seconds), read in pieces."""
    step = 1 << 20
    j = cols.index["t"]
    for a in range(0, arr.shape[0], step):
        v = arr[a:a + step]
        v = np.asarray(v[arr.dtype.names[j]] if arr.dtype.names else v[:, j], dtype=float) * cols.t_scale
        t0 = C.first_finite(v)
        if t0 is not None:
            return t0
    return None


def iter_npy(path: str, rows: int | None = None, rate: float | None = None, **_ignored):
    """``.npy`` as :class:`Recording` chunks of at most ``rows`` rows (see :func:`ecompass.io.iter_chunks`)."""
    arr, cols = _open(path)
    n = arr.shape[0]
    t0 = None
    if "t" in cols.index:
        t0 = _first_time(arr, cols)
        if t0 is None:
            C.time_origin(path, np.array([np.nan]))
    step = n if not rows else int(rows)
    del arr
    for a in range(0, n, step):
        # A fresh mapping per chunk, unmapped after it: the pages already read leave the
        # resident set, so memory stays one chunk whatever the length of the file.
        part, _ = _open(path)
        data = _columns(part, cols, a, a + step)
        del part
        yield C.build(path, "npy", cols, data, t0, rate, a)


def read_npy(path: str, rate: float | None = None, **_ignored) -> Recording:
    """Read an ``.npy`` array (N x 6/7/9/10) or a structured array with named fields.

    Parameters
    ----------
    path : str
        ``.npy`` file.
    rate : float, optional
        Sample rate, Hz, for an array without a time column.
    """
    from .chunks import concat

    return concat(iter_npy(path, None, rate))
