"""Hamilton quaternions, scalar first, for the body-to-earth orientation.

Convention (the one ``heading`` writes and :func:`ecompass.fuse` returns):
``q = (w, x, y, z)`` rotates body vectors into the earth frame,
``v_earth = q ⊗ v_body ⊗ q*``. The earth frame is NED (x north, y east,
z down) or ENU (x east, y north, z up); VQF works in ENU.
"""
from __future__ import annotations

import numpy as np

#: The two earth frames ``--earth`` accepts.
EARTH_FRAMES = ("ned", "enu")
_S = np.sqrt(0.5)
#: Rotation taking ENU coordinates to NED coordinates (180 deg about (1, 1, 0)/sqrt 2).
ENU_TO_NED = np.array([0.0, _S, _S, 0.0])


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of quaternions, shape (..., 4), scalar first."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def conjugate(q: np.ndarray) -> np.ndarray:
    """``q*`` (the inverse of a unit quaternion), shape (..., 4)."""
    return np.asarray(q, float) * np.array([1.0, -1.0, -1.0, -1.0])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``q ⊗ v ⊗ q*`` for unit quaternions ``q`` (..., 4) and vectors ``v`` (..., 3), any unit."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _rows4(q: np.ndarray, name: str):
    """The compiled kernel ``name`` and ``q`` when ``q`` is contiguous float64 rows of 4, else None."""
    if q.ndim != 2 or q.shape[1] != 4 or q.dtype != np.float64 or not q.flags.c_contiguous:
        return None
    from . import compiled

    return compiled.kernel(name)


def normalise(q: np.ndarray) -> np.ndarray:
    """Unit quaternions with ``w >= 0`` (the same rotation), shape (..., 4)."""
    q = np.asarray(q, float)
    k = _rows4(q, "ecompass_quat_normalise")
    if k is not None:
        # The same operations in the same order, in one C pass (ecompass.compiled): the same bits.
        from .compiled import address

        out = np.empty(q.shape)
        if len(q):
            k(len(q), address(q), address(out))
        return out
    with np.errstate(invalid="ignore", divide="ignore"):
        q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def from_axis_angle(axis, angle_rad) -> np.ndarray:
    """Quaternion of a right-hand rotation by ``angle_rad`` (radians) about ``axis`` (any length)."""
    axis = np.asarray(axis, float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle_rad, float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def enu_to_ned(q_enu: np.ndarray) -> np.ndarray:
    """Body-to-ENU quaternions as body-to-NED quaternions (same body frame)."""
    return multiply(ENU_TO_NED, q_enu)


def ned_to_enu(q_ned: np.ndarray) -> np.ndarray:
    """Body-to-NED quaternions as body-to-ENU quaternions (same body frame)."""
    return multiply(conjugate(ENU_TO_NED), q_ned)


def to_earth(q_enu: np.ndarray, earth: str) -> np.ndarray:
    """Body-to-ENU quaternions expressed in ``earth`` (``"ned"`` or ``"enu"``), ``w >= 0``."""
    if earth not in EARTH_FRAMES:
        raise ValueError(f"earth frame {earth!r}: use ned or enu")
    q_enu = np.asarray(q_enu, float)
    k = _rows4(q_enu, "ecompass_quat_enu_to_ned") if earth == "ned" else None
    if k is not None:
        # multiply then normalise, the same operations in one C pass: the same bits.
        from .compiled import address

        out = np.empty(q_enu.shape)
        if len(out):
            k(len(out), address(q_enu), address(ENU_TO_NED), address(out))
        return out
    return normalise(enu_to_ned(q_enu) if earth == "ned" else q_enu)


def matrices(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) of unit quaternions (N, 4): column j is ``rotate(q, e_j)``.

    Parameters
    ----------
    q : numpy.ndarray, shape (N, 4)
        Unit quaternions, scalar first.
    """
    q = np.asarray(q, float)
    eye = np.eye(3)
    k = _rows4(q, "ecompass_quat_matrices")
    if k is None:
        return np.stack([rotate(q, eye[j]) for j in range(3)], axis=2)
    from .compiled import address

    # rotate's operations on each unit vector in one C pass: the same bits.
    r = np.empty((len(q), 3, 3))
    if len(q):
        k(len(q), address(q), address(eye), address(r))
    return r


def down_in_earth(earth: str) -> np.ndarray:
    """The downward unit vector in earth coordinates."""
    return np.array([0.0, 0.0, 1.0]) if earth == "ned" else np.array([0.0, 0.0, -1.0])


def heading_deg(q: np.ndarray, earth: str) -> np.ndarray:
    """Compass heading of body +x, degrees clockwise from north, [0, 360).

    Parameters
    ----------
    q : numpy.ndarray, shape (N, 4)
        Body-to-earth quaternions.
    earth : {"ned", "enu"}

    Returns
    -------
    numpy.ndarray, shape (N,)
        NaN where +x is within about 0.006 deg of vertical (as the per-sample heading).
    """
    from .heading import MIN_HORIZONTAL

    q = np.asarray(q, float)
    w, a, b, c = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    # Body +x in earth axes is the first column of the rotation matrix (closed form: no cross products).
    x0, x1 = 1.0 - 2.0 * (b * b + c * c), 2.0 * (a * b + w * c)
    north, east = (x0, x1) if earth == "ned" else (x1, x0)
    h = np.degrees(np.arctan2(east, north))
    with np.errstate(invalid="ignore"):
        h = np.where(np.hypot(north, east) > MIN_HORIZONTAL, h, np.nan)
    h = np.where(h < 0, h + 360.0, h)
    return np.where(h >= 360.0, h - 360.0, h)


def down_in_body(q: np.ndarray, earth: str) -> np.ndarray:
    """Unit gravity direction in body axes, shape (N, 3), from body-to-earth quaternions."""
    q = np.asarray(q, float)
    w, a, b, c = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    # Earth z in body axes is the third row of the rotation matrix; down is +z in NED, -z in ENU.
    z = np.stack([2.0 * (a * c - w * b), 2.0 * (b * c + w * a), 1.0 - 2.0 * (a * a + b * b)], axis=-1)
    return z if earth == "ned" else -z


def from_triad(down: np.ndarray, mag: np.ndarray, earth: str = "ned", out: np.ndarray | None = None) -> np.ndarray:
    """Body-to-earth quaternions from gravity and field directions (the static compass).

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction in body axes, any scale (g).
    mag : numpy.ndarray, shape (N, 3)
        Calibrated field in body axes, any scale (Gauss).
    earth : {"ned", "enu"}
    out : numpy.ndarray, shape (N, 4), optional
        A C-contiguous float64 array to write the quaternions into (a caller's reused buffer).

    Returns
    -------
    numpy.ndarray, shape (N, 4)
        NaN rows where the heading is undefined.
    """
    from . import compiled
    from .heading import level_frame

    lib = compiled.columns()
    d_, m_ = np.atleast_2d(np.asarray(down, float)), np.atleast_2d(np.asarray(mag, float))
    if lib is not None and d_.ndim == 2 and d_.shape == m_.shape and d_.shape[1] == 3:
        # The same operations in the same order in one C pass (ecompass.compiled): the same bits.
        d_, m_ = (a if a.strides[1] == 8 and a.strides[0] % 8 == 0 else np.ascontiguousarray(a) for a in (d_, m_))
        from .row_threads import split_rows

        q = np.empty((len(d_), 4)) if out is None else out
        da, ds, ma, ms, qa = compiled.address(d_), d_.strides[0], compiled.address(m_), m_.strides[0], compiled.address(q)
        enu = int(earth != "ned")
        split_rows(len(q), lambda a, b: lib.ecompass_triad_quaternion(b - a, da + a * ds, ds // 8, ma + a * ms,
                                                                      ms // 8, enu, qa + 32 * a))
        return q
    n, e, d = level_frame(down, mag)
    rows = (n, e, d) if earth == "ned" else (e, n, -d)
    r = np.stack(rows, axis=1)   # earth-from-body: row i is earth axis i in body coordinates
    if out is None:
        return from_matrix(r)
    out[...] = from_matrix(r)
    return out


def from_matrix(r: np.ndarray) -> np.ndarray:
    """Quaternions (N, 4), ``w >= 0``, of rotation matrices (N, 3, 3) with ``v_earth = R v_body``."""
    r = np.asarray(r, float)
    tr = np.trace(r, axis1=-2, axis2=-1)
    # Shepperd: take the largest of the four diagonal combinations for stability.
    cand = np.stack([1 + tr, 1 + 2 * r[..., 0, 0] - tr, 1 + 2 * r[..., 1, 1] - tr, 1 + 2 * r[..., 2, 2] - tr], -1)
    k = np.argmax(np.nan_to_num(cand, nan=-1.0), axis=-1)
    q = np.empty(r.shape[:-2] + (4,))
    s = np.sqrt(np.maximum(np.take_along_axis(cand, k[..., None], -1)[..., 0], 1e-300)) * 2
    m = k == 0
    q[m] = np.stack([s[m] / 4, (r[m, 2, 1] - r[m, 1, 2]) / s[m], (r[m, 0, 2] - r[m, 2, 0]) / s[m],
                     (r[m, 1, 0] - r[m, 0, 1]) / s[m]], -1)
    m = k == 1
    q[m] = np.stack([(r[m, 2, 1] - r[m, 1, 2]) / s[m], s[m] / 4, (r[m, 0, 1] + r[m, 1, 0]) / s[m],
                     (r[m, 0, 2] + r[m, 2, 0]) / s[m]], -1)
    m = k == 2
    q[m] = np.stack([(r[m, 0, 2] - r[m, 2, 0]) / s[m], (r[m, 0, 1] + r[m, 1, 0]) / s[m], s[m] / 4,
                     (r[m, 1, 2] + r[m, 2, 1]) / s[m]], -1)
    m = k == 3
    q[m] = np.stack([(r[m, 1, 0] - r[m, 0, 1]) / s[m], (r[m, 0, 2] + r[m, 2, 0]) / s[m],
                     (r[m, 1, 2] + r[m, 2, 1]) / s[m], s[m] / 4], -1)
    bad = ~np.all(np.isfinite(r), axis=(-2, -1))
    q[bad] = np.nan
    return normalise(q)


def interpolate(t_src: np.ndarray, q: np.ndarray, t_dst: np.ndarray) -> np.ndarray:
    """Quaternions at times ``t_dst`` (s) by normalised linear interpolation between neighbours.

    Adjacent samples are made to lie in the same hemisphere first, so the
    interpolation takes the short way; times outside ``t_src`` get the end value.
    """
    q = np.asarray(q, float)
    flip = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0
    sign = np.concatenate([[1.0], np.cumprod(np.where(flip, -1.0, 1.0))])
    q = q * sign[:, None]
    from . import compiled

    k = compiled.kernel("ecompass_quat_interp")
    xs, xd = np.asarray(t_src, float), np.asarray(t_dst, float)
    if (k is not None and q.ndim == 2 and q.shape == (len(xs), 4) and xs.ndim == 1 and xd.ndim == 1 and len(xs)
            and np.isfinite(xs).all() and np.isfinite(xd).all() and (len(xs) == 1 or (np.diff(xs) > 0).all())):
        # np.interp's steps for increasing finite times, the four components at once and normalised:
        # the same numbers (numpy's own search gives the one j with xp[j] <= x < xp[j + 1]).
        xs, xd, q = np.ascontiguousarray(xs), np.ascontiguousarray(xd), np.ascontiguousarray(q)
        out, slopes = np.empty((len(xd), 4)), np.empty((max(len(xs) - 1, 1), 4))
        a = compiled.address
        if len(out):
            k(len(xd), a(xd), len(xs), a(xs), a(q), a(slopes), a(out))
        return out
    cols = [np.interp(t_dst, t_src, q[:, j]) for j in range(4)]
    k = compiled.kernel("ecompass_quat_normalise_columns")
    if k is None or cols[0].ndim != 1:
        return normalise(np.stack(cols, axis=1))
    # np.stack then normalise in one C pass (the same operations on the same values).
    a = compiled.address
    out = np.empty((len(cols[0]), 4))
    if len(out):
        k(len(out), a(cols[0]), a(cols[1]), a(cols[2]), a(cols[3]), a(out))
    return out
