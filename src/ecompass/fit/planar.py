"""The application note's 2-D method, expressed as a body-frame calibration.

The note tilt-compensates the field, takes the hard-iron offset as the
mid-range (max+min)/2 of each horizontal axis, finds the ellipse major axis
as the single sample of largest radius and the scale factor as the ratio of
the largest to the smallest radius, then rotates, scales x and rotates back.

As a body-frame calibration ``m_cal = M (m - b)`` this is exact for a level
body in a z-down frame and a good approximation for small tilts:
``b = (x_off, y_off, 0)`` and ``M = blockdiag(R(theta) diag(1/s, 1) R(-theta), 1)``.
The z offset is not observable from level turns and is left at 0.
"""
from __future__ import annotations

import numpy as np

from ..heading import horizontal_field


def rot2(theta: float) -> np.ndarray:
    """2-D rotation by ``theta`` radians (counter-clockwise)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


def note_hard_iron(hx: np.ndarray, hy: np.ndarray):
    """Mid-range offsets of the tilt-compensated horizontal field, Gauss."""
    return 0.5 * (np.max(hx) + np.min(hx)), 0.5 * (np.max(hy) + np.min(hy))


def note_soft_iron(hx: np.ndarray, hy: np.ndarray):
    """Major-axis angle (rad) and major/minor scale factor from sample extremes.

    The major axis is the sample of largest radius; the minor axis length is
    the smallest radius of any sample (for a centred ellipse it lies on the
    minor axis).
    """
    r = np.hypot(hx, hy)
    k = int(np.argmax(r))
    theta = float(np.arctan2(hy[k], hx[k]))
    return theta, float(r[k] / np.min(r))


def soft_iron_matrix_2d(theta: float, scale: float) -> np.ndarray:
    """``R(theta) diag(1/scale, 1) R(-theta)``: shrink the major axis onto the minor."""
    return rot2(theta) @ np.diag([1.0 / scale, 1.0]) @ rot2(-theta)


def note_2d_fit(down: np.ndarray, mag: np.ndarray):
    """Fit the note's 2-D model on body-frame data.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes.
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss, body axes.

    Returns
    -------
    offset : numpy.ndarray, shape (3,)
    matrix : numpy.ndarray, shape (3, 3)
    details : dict
        ``x_offset``, ``y_offset``, ``theta`` (rad) and ``scale_factor``.
    """
    p = level_axes(down)
    h = horizontal_field(down, mag)
    xo, yo = note_hard_iron(h[:, 0], h[:, 1])
    theta, s = note_soft_iron(h[:, 0] - xo, h[:, 1] - yo)
    mh = np.eye(3)
    mh[:2, :2] = soft_iron_matrix_2d(theta, s)
    return (p @ np.array([xo, yo, 0.0]), p @ mh @ p,
            {"x_offset": xo, "y_offset": yo, "theta": theta, "scale_factor": s})


def level_axes(down: np.ndarray) -> np.ndarray:
    """Map from the level frame (forward, right, down) to body axes at level.

    ``diag(1, 1, 1)`` for a z-down body and ``diag(1, -1, -1)`` for a z-up
    body (or one mounted upside down). Raises :class:`UserError` when body z
    is not near vertical, because a 2-D model then has no meaning.
    """
    from ..errors import UserError

    d = np.asarray(down, float)
    dz = np.median(d[:, 2] / np.linalg.norm(d, axis=1))
    if abs(dz) < np.cos(np.radians(45.0)):
        raise UserError(
            "2-D calibration needs body z near vertical, but it is tilted "
            f"{np.degrees(np.arccos(min(1.0, abs(dz)))):.0f} deg on average; "
            "remap the axes with --accel-axes/--mag-axes or use a 3-D model")
    return np.diag([1.0, np.sign(dz), np.sign(dz)])
