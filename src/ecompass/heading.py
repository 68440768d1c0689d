"""Tilt-compensated heading, roll and pitch from body-frame down and field.

Heading uses the cross-product form, valid in any right-handed body frame
without trigonometric tilt angles::

    d = down / |down|;  E = d x m (east);  N = E x d (north)
    heading = atan2(E . x, N . x)

It is the compass heading of the body +x axis, clockwise from magnetic north
seen from above, in [0, 360) degrees.
"""
from __future__ import annotations

import numpy as np

from .conventions import Frame

#: Shortest horizontal projection of unit +x that still has a heading.
MIN_HORIZONTAL = 1e-4


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def level_frame(down: np.ndarray, mag: np.ndarray):
    """North, east and down unit vectors expressed in body axes.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction in body axes, any scale (g).
    mag : numpy.ndarray, shape (N, 3)
        Calibrated field in body axes, any scale (Gauss).

    Returns
    -------
    n, e, d : numpy.ndarray, shape (N, 3)
        Unit vectors; rows are NaN where the field is parallel to down, zero,
        or not finite.
    """
    d = _unit(np.asarray(down, float))
    e = _unit(np.cross(d, np.asarray(mag, float)))
    n = np.cross(e, d)
    return n, e, d


def heading_deg(down: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Magnetic heading of body +x, degrees clockwise from north, in [0, 360).

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3) or (3,)
        Gravity direction in body axes (g).
    mag : numpy.ndarray, shape (N, 3) or (3,)
        Calibrated field in body axes (Gauss).

    Returns
    -------
    numpy.ndarray, shape (N,) or scalar
        NaN where the heading is undefined (zero or non-finite input, field
        parallel to gravity, body +x within about 0.006 deg of vertical).
    """
    down = np.asarray(down, float)
    scalar = down.ndim == 1
    n, e, _ = level_frame(np.atleast_2d(down), np.atleast_2d(mag))
    h = np.degrees(np.arctan2(e[:, 0], n[:, 0]))
    # +x within ~0.006 deg of vertical has no heading (same rule as the C library).
    with np.errstate(invalid="ignore"):
        h = np.where(np.hypot(e[:, 0], n[:, 0]) > MIN_HORIZONTAL, h, np.nan)
    h = np.where(h < 0, h + 360.0, h)
    h = np.where(h >= 360.0, h - 360.0, h)  # -0.0 + 360 rounds to 360.0
    return h[0] if scalar else h


def roll_pitch_deg(down: np.ndarray, frame: str = Frame.Z_DOWN.value):
    """Roll and pitch of the body, degrees.

    Pitch is the elevation of body +x above the horizon (nose up positive),
    ``asin(-d_x)``. Roll is the right-hand rotation about body +x that takes
    the level attitude to the current one (right side down positive):
    ``atan2(d_y, d_z)`` in a z-down frame and ``atan2(-d_y, -d_z)`` in a z-up
    frame. Both are in (-180, 180] and NaN for a zero or non-finite vector.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction in body axes (g).
    frame : {"z-down", "z-up"}
        Which way body z points when level.
    """
    d = _unit(np.atleast_2d(np.asarray(down, float)))
    pitch = np.degrees(np.arcsin(np.clip(-d[:, 0], -1.0, 1.0)))
    s = 1.0 if Frame(frame) == Frame.Z_DOWN else -1.0
    roll = np.degrees(np.arctan2(s * d[:, 1], s * d[:, 2]))
    return roll, pitch


def horizontal_field(down: np.ndarray, mag: np.ndarray):
    """Tilt-compensated field in the heading-aligned level frame.

    Returns the components of ``mag`` along the horizontal projection of body
    +x (``hx``), the horizontal direction 90 deg clockwise from it (``hy``),
    and down (``hz``). For a level body in a z-down frame these are just
    ``mx, my, mz``; ``atan2(-hy, hx)`` is the heading.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes.
    mag : numpy.ndarray, shape (N, 3)
        Field, body axes (Gauss).

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        ``[hx, hy, hz]`` in the units of ``mag``.
    """
    d = _unit(np.atleast_2d(np.asarray(down, float)))
    x = np.array([1.0, 0.0, 0.0])
    fx = _unit(x - d[:, :1] * d)        # body x projected on the horizontal
    fy = np.cross(d, fx)                # 90 deg clockwise from fx seen from above
    m = np.atleast_2d(np.asarray(mag, float))
    return np.stack([np.einsum("ij,ij->i", m, fx), np.einsum("ij,ij->i", m, fy),
                     np.einsum("ij,ij->i", m, d)], axis=1)
