"""Apply a calibration: ``m_cal = M (m_raw - b)``."""
from __future__ import annotations

import numpy as np

#: Samples per block: the subtracted block (96 kB) stays in cache for the product, and below
#: the allocator's mmap threshold (128 kB), so a call does not fault in fresh pages for it.
CHUNK = 4096


def apply_calibration(mag: np.ndarray, offset: np.ndarray, matrix: np.ndarray,
                      out: np.ndarray | None = None) -> np.ndarray:
    """Correct raw field samples.

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3) or (3,)
        Raw field, Gauss, body axes.
    offset : array_like, shape (3,)
        Hard-iron offset ``b``, Gauss.
    matrix : array_like, shape (3, 3)
        Soft-iron (and alignment) matrix ``M``, dimensionless.
    out : numpy.ndarray, shape (N, 3), optional
        Where to write the result (may be ``mag`` itself).

    Returns
    -------
    numpy.ndarray
        ``M (m - b)`` for each sample, Gauss, same shape as ``mag``.
    """
    mag = np.asarray(mag, float)
    b = np.asarray(offset, float)
    mt = np.asarray(matrix, float).T
    if mag.ndim != 2 or mag.shape[1] != 3 or b.shape != (3,):
        res = (mag - b) @ mt
        if out is None:
            return res
        out[...] = res
        return out
    if out is None:
        out = np.empty(mag.shape)
    # Block by block: the subtracted block stays in cache for the product, and
    # no full-size temporary is made for ``m - b``. No block of one row unless the
    # input is one row: numpy takes a vector product there, rounded unlike the
    # rows of a matrix product, and the result would differ from (m - b) @ M.T.
    n = len(mag)
    bounds = list(range(0, n, CHUNK)) + [n]
    if len(bounds) > 2 and bounds[-1] - bounds[-2] == 1:
        del bounds[-2]
    tmp = np.empty((min(n, CHUNK + 1), 3))
    b = np.ascontiguousarray(b)
    for i, j in zip(bounds[:-1], bounds[1:]):
        t = tmp[:j - i]
        _minus_offset(mag[i:j], b, t)
        np.matmul(t, mt, out=out[i:j])
    return out


def _minus_offset(mag: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out[...] = mag - b`` for (k, 3) rows, by the compiled kernel where built (numpy's
    broadcast over rows of 3 takes longer than the 3 x 3 product itself)."""
    from . import compiled

    lib = compiled.columns()
    if lib is None or mag.strides[1] != 8 or mag.strides[0] % 8 or not out.flags.c_contiguous:
        np.subtract(mag, b, out=out)
        return
    if len(mag):
        lib.ecompass_subtract_rows(len(mag), compiled.address(mag), mag.strides[0] // 8, compiled.address(b),
                                   compiled.address(out))
