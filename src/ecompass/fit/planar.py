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
from .ellipsoid import quadric_centre, sqrt_spd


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


# ------------------------------------------------------------ improved 2-D model


def level_rotation(down: np.ndarray) -> np.ndarray:
    """Rotation ``U`` from body axes to the mean level frame (mean gravity on +z).

    It is the smallest rotation taking the mean gravity direction onto +z,
    except for a body that is (nearly) upside down, where it is the 180 deg
    turn about body x (so a z-up board gives ``diag(1, -1, -1)`` as in
    :func:`level_axes`).

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction samples, body axes, g (quasi-static ones).
    """
    d = np.asarray(down, float)
    d = d[np.all(np.isfinite(d), axis=1)]
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    g = np.median(u, axis=0)
    g /= np.linalg.norm(g)
    z = np.array([0.0, 0.0, 1.0])
    if g[2] < -0.5:                       # upside down: flip about x first
        flip = np.diag([1.0, -1.0, -1.0])
        return _smallest_rotation(flip @ g, z) @ flip
    return _smallest_rotation(g, z)


def _smallest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix turning unit vector ``a`` onto unit vector ``b`` (not antiparallel)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def tilt_deg(down: np.ndarray, level: np.ndarray) -> np.ndarray:
    """Angle of each gravity sample from the mean level frame's +z, degrees."""
    d = np.asarray(down, float) @ level.T
    n = np.linalg.norm(d, axis=1)
    return np.degrees(np.arccos(np.clip(d[:, 2] / np.where(n > 0, n, 1.0), -1.0, 1.0)))


def conic_fit_2d(x: np.ndarray, y: np.ndarray, ellipse: bool = True, weights: np.ndarray | None = None):
    """Algebraic circle or ellipse fit to points (Gauss).

    Returns ``(centre (2,), S2 (2, 2))`` with ``|S2 (p - centre)| = 1`` on the
    fitted curve (``S2`` symmetric), or ``None`` when the points do not
    define an ellipse.
    """
    cx, cy = np.median(x), np.median(y)
    sc = float(np.median(np.hypot(x - cx, y - cy))) or 1.0
    u, v = (x - cx) / sc, (y - cy) / sc
    one = np.ones_like(u)
    if ellipse:
        d = np.column_stack([u * u, 2 * u * v, v * v, u, v, one])
    else:
        d = np.column_stack([u * u + v * v, u, v, one])
    if weights is not None:
        d = d * np.sqrt(weights)[:, None]
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    c = vt[-1]
    if ellipse:
        a = np.array([[c[0], c[1]], [c[1], c[2]]])
        g = c[3:5]
        k0 = c[5]
    else:
        a = np.eye(2) * c[0]
        g = c[1:3]
        k0 = c[3]
    out = quadric_centre(a, g, k0)
    if out is None:
        return None
    ctr, q = out
    return np.array([cx, cy]) + sc * ctr, sqrt_spd(q) / sc


def azimuth_coverage(hx: np.ndarray, hy: np.ndarray, bins: int = 72) -> float:
    """Degrees of azimuth (5-degree bins) visited by the horizontal field."""
    from ..coverage import azimuth_coverage_deg

    return azimuth_coverage_deg(hx, hy, bins)
