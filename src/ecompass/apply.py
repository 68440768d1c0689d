"""Apply a calibration: ``m_cal = M (m_raw - b)``."""
from __future__ import annotations

import numpy as np

#: Samples per block: the subtracted block stays in cache for the product.
CHUNK = 16384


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
    if mag.ndim != 2 or len(mag) <= CHUNK:
        res = (mag - b) @ mt
        if out is None:
            return res
        out[...] = res
        return out
    if out is None:
        out = np.empty(mag.shape)
    # Block by block: one pass over memory instead of a full-size temporary
    # for ``m - b`` followed by a second pass for the product.
    tmp = np.empty((CHUNK, mag.shape[1]))
    for i in range(0, len(mag), CHUNK):
        j = min(len(mag), i + CHUNK)
        t = tmp[:j - i]
        np.subtract(mag[i:j], b, out=t)
        np.matmul(t, mt, out=out[i:j])
    return out
