"""Quasi-static samples: where the accelerometer gives the gravity direction.

Only these samples may be used where the fit needs gravity (the dip-angle
residual, the alignment rotation, tilt compensation in the 2-D model):
linear acceleration turns the accelerometer away from vertical.
"""
from __future__ import annotations

import numpy as np

#: Allowed deviation of |a| from 1 g, g.
ACCEL_TOL_G = 0.03
#: Allowed body rate, rad/s (a looser gate than the heading evaluation's: a slow
#: turn does not corrupt gravity, only a fast one, through the centripetal term
#: and the accelerometer-to-magnetometer time offset).
GYRO_TOL_RAD_S = 1.0


def static_mask(down: np.ndarray, gyro: np.ndarray | None = None, accel_tol_g: float = ACCEL_TOL_G,
                gyro_tol_rad_s: float = GYRO_TOL_RAD_S) -> np.ndarray:
    """Samples whose accelerometer reads gravity alone, within tolerances.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction from the accelerometer, g.
    gyro : numpy.ndarray, shape (N, 3), optional
        Body rates, rad/s.
    accel_tol_g : float
        Allowed deviation of ``|a|`` from 1 g, g.
    gyro_tol_rad_s : float
        Allowed body rate, rad/s (used only when ``gyro`` is given).

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
    """
    down = np.asarray(down, float)
    n = np.linalg.norm(down, axis=1)
    ok = np.isfinite(n) & (np.abs(n - 1.0) < accel_tol_g)
    if gyro is not None:
        g = np.linalg.norm(np.asarray(gyro, float), axis=1)
        ok &= ~np.isfinite(g) | (g < gyro_tol_rad_s)
    return ok


def unit_down(down: np.ndarray) -> np.ndarray:
    """Unit gravity direction (rows of zeros stay zero)."""
    down = np.asarray(down, float)
    n = np.linalg.norm(down, axis=1, keepdims=True)
    return down / np.where(n > 0, n, 1.0)
