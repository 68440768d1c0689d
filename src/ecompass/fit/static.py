"""Quasi-static samples: where the accelerometer gives the gravity direction.

Only these samples may be used where the fit needs gravity (the dip-angle
residual, the alignment rotation, tilt compensation in the 2-D model):
linear acceleration turns the accelerometer away from vertical.

Which orientations the sensor visited (the planarity and coverage decisions,
the axis search of ``inspect``) is a different question: it takes
:func:`orientation_mask`, the accelerometer gate alone, since a hand-turned
recording is tilted mostly while it turns, so the gyro's gate would leave
only its (level) rests.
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


def orientation_mask(down: np.ndarray, accel_tol_g: float = ACCEL_TOL_G) -> np.ndarray:
    """Samples whose accelerometer is good enough to say which orientation the sensor was in.

    The ``|a|`` gate of :func:`static_mask` without the gyro's: a turn at a few
    rad/s tilts the measured gravity by a few degrees at most (the centripetal
    term of a sensor some centimetres from the axis), small against what the
    planarity test (12 deg) and the 5-degree coverage bins resolve, while on a
    hand-turned recording the tilted orientations are visited only while
    turning. Without a gyro it equals :func:`static_mask`.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction from the accelerometer, g.
    accel_tol_g : float
        Allowed deviation of ``|a|`` from 1 g, g.

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
    """
    return static_mask(down, None, accel_tol_g)


def unit_down(down: np.ndarray) -> np.ndarray:
    """Unit gravity direction (rows of zeros stay zero)."""
    down = np.asarray(down, float)
    n = np.linalg.norm(down, axis=1, keepdims=True)
    return down / np.where(n > 0, n, 1.0)
