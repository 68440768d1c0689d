"""Apply a calibration: ``m_cal = M (m_raw - b)``."""
from __future__ import annotations

import numpy as np

#: Samples per block: the subtracted block (96 kB) stays in cache for the product, and below
#: the allocator's mmap threshold (128 kB), so a call does not fault in fresh pages for it.
CHUNK = 4096
#: Up to this many samples the whole array is one block (384 kB of subtracted rows, still in the
#: L2 cache for the product): at 10^4 rows the calls of three blocks cost more than the cache saves.
ONE_BLOCK = 4 * CHUNK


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
    n = len(mag)
    b = np.ascontiguousarray(b)
    if n <= ONE_BLOCK:
        # One block: one subtraction and one product (the whole product's rounding, by definition).
        tmp = np.empty((n, 3))
        sub = _subtract_rows(mag, b, tmp)
        if sub is None:
            np.subtract(mag, b, out=tmp)
        else:
            sub(0, n)
        return np.matmul(tmp, mt, out=out)
    # Block by block: the subtracted block stays in cache for the product, and
    # no full-size temporary is made for ``m - b``. No block of one row: numpy
    # takes a vector product there, rounded unlike the rows of a matrix product,
    # and the result would differ from (m - b) @ M.T.
    bounds = list(range(0, n, CHUNK)) + [n]
    if bounds[-1] - bounds[-2] == 1:
        del bounds[-2]
    tmp = np.empty((CHUNK + 1, 3))
    sub = _subtract_rows(mag, b, tmp)
    for i, j in zip(bounds[:-1], bounds[1:]):
        t = tmp[:j - i]
        if sub is None:
            np.subtract(mag[i:j], b, out=t)
        else:
            sub(i, j)
        np.matmul(t, mt, out=out[i:j])
    return out


def _subtract_rows(mag: np.ndarray, b: np.ndarray, tmp: np.ndarray):
    """``f(i, j)``: ``tmp[:j - i] = mag[i:j] - b`` by the compiled kernel, or None where it is not
    built or ``mag``'s rows are not of 3 contiguous doubles (then numpy's subtraction runs: the same
    bits; the kernel because numpy's broadcast over rows of 3 takes longer than the 3 x 3 product).
    Addresses are taken once per call, not per block (the per-call cost matters at 10^4 rows)."""
    from . import compiled

    lib = compiled.columns()
    if lib is None or mag.strides[1] != 8 or mag.strides[0] % 8 or not tmp.flags.c_contiguous:
        return None
    fn = lib.ecompass_subtract_rows
    base, step = compiled.address(mag), mag.strides[0]
    stride, pb, pt = step // 8, compiled.address(b), compiled.address(tmp)

    def sub(i, j):
        fn(j - i, base + i * step, stride, pb, pt)
    return sub
