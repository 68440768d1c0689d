"""Apply a calibration: ``m_cal = M (m_raw - b)``."""
from __future__ import annotations

import numpy as np


def apply_calibration(mag: np.ndarray, offset: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """Correct raw field samples.

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3) or (3,)
        Raw field, Gauss, body axes.
    offset : array_like, shape (3,)
        Hard-iron offset ``b``, Gauss.
    matrix : array_like, shape (3, 3)
        Soft-iron (and alignment) matrix ``M``, dimensionless.

    Returns
    -------
    numpy.ndarray
        ``M (m - b)`` for each sample, Gauss, same shape as ``mag``.
    """
    mag = np.asarray(mag, float)
    return (mag - np.asarray(offset, float)) @ np.asarray(matrix, float).T
