"""Tilt-compensated heading, roll and pitch from body-frame down and field.

Heading uses the cross-product form, valid in any right-handed body frame
without trigonometric tilt angles::

    d = down / |down|;  E = d x m (east);  N = E x d (north)
    heading = atan2(E . x, N . x)

It is the compass heading of the body +x axis, clockwise from magnetic north
seen from above, in [0, 360) degrees.

The kernels evaluate it in closed form on columns, without normalising:
with ``s = dy² + dz²``,

    E'x = dy mz - dz my                      (E' = d x m)
    N'x = mx s - dx (dy my + dz mz)           (N' = E' x d)
    heading = atan2(|d| E'x, N'x)

(the common positive factor ``|E'| |d|`` drops out of the atan2), which is
a few multiply-adds, one square root and one atan2 per sample. They work on
blocks of :data:`CHUNK` samples so the intermediates stay in cache.

Where the package's compiled kernels are built (:mod:`ecompass.compiled`,
``c/host/columns.c``) the algebra of a block is one fused C pass that writes
the atan2 arguments, numpy's vectorised ``arctan2``/``arcsin`` take them, and
a second C pass turns radians into degrees: the same operations in the same
order as the numpy blocks below, so the same numbers, in about a third of the
time. Without the build the numpy blocks run.
"""
from __future__ import annotations

import numpy as np

from . import compiled
from .conventions import Frame

#: Shortest horizontal projection of unit +x that still has a heading.
MIN_HORIZONTAL = 1e-4
#: Samples per block: a dozen float64 work rows of this length fit in L2 cache.
CHUNK = 16384
_DEG = 180.0 / np.pi
_H2 = MIN_HORIZONTAL ** 2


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


class _Work:
    """Reusable column buffers for one call (rows of ``CHUNK`` float64)."""

    def __init__(self, n: int, rows: int):
        self.buf = np.empty((rows, min(n, CHUNK)))

    def rows(self, k: int) -> np.ndarray:
        return self.buf[:, :k]


def _heading_block(d: np.ndarray, m: np.ndarray, out: np.ndarray, w: np.ndarray,
                   roll: np.ndarray | None = None, pitch: np.ndarray | None = None,
                   z_sign: float = 1.0) -> None:
    """Heading (and optionally roll and pitch) of one block, written into ``out``.

    ``w`` is a (12, k) work array; ``d`` and ``m`` are (k, 3) blocks.
    """
    np.copyto(w[0:3], d.T)          # columns: one strided read, then contiguous passes
    np.copyto(w[3:6], m.T)
    dx, dy, dz, mx, my, mz, s, d2, ey, p, t, r = w
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        np.multiply(dy, dy, out=s)
        np.multiply(dz, dz, out=t)
        s += t
        np.multiply(dx, dx, out=d2)
        d2 += s
        np.sqrt(d2, out=r)
        # ey = -|d| E'x and p = -N'x: atan2(-y, -x) + 180 deg lands in [0, 360].
        np.multiply(dz, my, out=ey)
        np.multiply(dy, mz, out=t)
        ey -= t
        ey *= r
        np.multiply(dy, my, out=p)
        np.multiply(dz, mz, out=t)
        p += t
        p *= dx
        np.multiply(mx, s, out=t)
        p -= t
        np.arctan2(ey, p, out=out)
        out *= _DEG
        out += 180.0
        # No heading: +x within MIN_HORIZONTAL of vertical (also zero or non-finite
        # gravity), field parallel to gravity or zero (E' = 0), non-finite field or
        # products out of range. Every row gets the same test, whatever its block.
        d2 *= _H2
        ok = s > d2
        np.multiply(ey, ey, out=t)
        np.multiply(p, p, out=d2)
        t += d2
        ok &= (t > 0) & (t < np.inf)
        if pitch is not None:
            np.divide(dx, r, out=t)
            np.negative(t, out=t)
            np.clip(t, -1.0, 1.0, out=t)
            np.arcsin(t, out=pitch)
            pitch *= _DEG
            if z_sign < 0:
                np.negative(dy, out=dy)   # dy, dz are not needed after this
                np.negative(dz, out=dz)
            np.arctan2(dy, dz, out=roll)
            roll *= _DEG
        wrap = out >= 360.0               # atan2 gave +pi: a heading a hair below 360
        if wrap.any():
            out[wrap] = 0.0
        if not ok.all():
            out[~ok] = np.nan
            if roll is not None:
                roll[~(np.isfinite(r) & (r > 0))] = np.nan


def _rows(a: np.ndarray) -> np.ndarray:
    """``a`` as rows of 3 adjacent float64 values (what the C kernels read)."""
    if a.strides[1] != 8 or a.strides[0] % 8:
        return np.ascontiguousarray(a)
    return a


#: Rows from which the heading blocks run on two threads. Each block goes back to Python between its C
#: passes and numpy's arctan2, and below this the two threads slowed each other (idle, 2026-12-15: at 10^5
#: rows heading_deg took 1.4x the time of one thread, at 2*10^5 the same, at 4*10^5 0.65x).
THREAD_MIN_ROWS = 1 << 18


def _compiled_blocks(lib, d, m, out, roll, pitch, z_sign: float) -> None:
    """The blocks of :func:`_heading_block` through the C kernels (same numbers), on two threads
    (:func:`ecompass.row_threads.split_rows`: the C passes and numpy's ufuncs run without the GIL)."""
    from .row_threads import split_rows

    d, m = _rows(d), _rows(m)
    n = len(d)
    da, ma, oa = compiled.address(d), compiled.address(m), compiled.address(out)
    ds, ms = d.strides[0], m.strides[0]
    if roll is None:
        args, finish = lib.ecompass_heading_args, lib.ecompass_heading_finish

        def rows(start, stop):
            k0 = min(stop - start, CHUNK)
            w = np.empty((2, k0))          # each thread its own work columns
            wa, step = compiled.address(w), 8 * k0
            y, x = w
            for i in range(start, stop, CHUNK):
                k = min(CHUNK, stop - i)
                args(k, da + i * ds, ds // 8, ma + i * ms, ms // 8, _H2, wa, wa + step)
                np.arctan2(y[:k], x[:k], out=out[i:i + k])
                finish(k, _DEG, oa + 8 * i)
        split_rows(n, rows, THREAD_MIN_ROWS)
        return
    args, finish = lib.ecompass_attitude_args, lib.ecompass_attitude_finish
    ra, pa = compiled.address(roll), compiled.address(pitch)

    def rows(start, stop):
        k0 = min(stop - start, CHUNK)
        w = np.empty((5, k0))
        wa, step = compiled.address(w), 8 * k0
        y, x, asin_arg, ry, rx = w
        for i in range(start, stop, CHUNK):
            k = min(CHUNK, stop - i)
            args(k, da + i * ds, ds // 8, ma + i * ms, ms // 8, _H2, z_sign,
                 wa, wa + step, wa + 2 * step, wa + 3 * step, wa + 4 * step)
            np.arctan2(y[:k], x[:k], out=out[i:i + k])
            np.arcsin(asin_arg[:k], out=pitch[i:i + k])
            np.arctan2(ry[:k], rx[:k], out=roll[i:i + k])
            finish(k, _DEG, oa + 8 * i, ra + 8 * i, pa + 8 * i)
    split_rows(n, rows, THREAD_MIN_ROWS)


def _blocks(down, mag, with_attitude: bool, frame: str = Frame.Z_DOWN.value, out=None):
    d = np.asarray(down, float)
    m = np.asarray(mag, float)
    if d.ndim != 2 or d.shape != m.shape:
        d, m = np.broadcast_arrays(np.atleast_2d(d), np.atleast_2d(m))
    if d.shape[-1] != 3 or d.ndim != 2:
        raise ValueError(f"down and mag need 3 components per row, got shape {d.shape}")
    n = len(d)
    if out is not None:
        out, roll, pitch = out
    else:
        out = np.empty(n)
        roll = np.empty(n) if with_attitude else None
        pitch = np.empty(n) if with_attitude else None
    z_sign = 1.0 if Frame(frame) == Frame.Z_DOWN else -1.0
    lib = compiled.columns()
    if lib is not None and n:
        _compiled_blocks(lib, d, m, out, roll, pitch, z_sign)
        return out, roll, pitch
    w = _Work(n, 12)
    for i in range(0, n, CHUNK):
        j = min(n, i + CHUNK)
        _heading_block(d[i:j], m[i:j], out[i:j], w.rows(j - i),
                       None if roll is None else roll[i:j], None if pitch is None else pitch[i:j], z_sign)
    return out, roll, pitch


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
    scalar = np.ndim(down) == 1
    h, _, _ = _blocks(down, mag, False)
    return h[0] if scalar else h


def attitude_deg(down: np.ndarray, mag: np.ndarray, frame: str = Frame.Z_DOWN.value, out=None):
    """Heading, roll and pitch in one pass (see :func:`heading_deg`, :func:`roll_pitch_deg`).

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction in body axes (g).
    mag : numpy.ndarray, shape (N, 3)
        Calibrated field in body axes (Gauss).
    frame : {"z-down", "z-up"}
        Which way body z points when level.
    out : tuple of 3 numpy.ndarray, shape (N,), optional
        Contiguous float64 arrays to write heading, roll and pitch into (a caller's reused buffers).

    Returns
    -------
    heading, roll, pitch : numpy.ndarray, shape (N,)
        Degrees; heading in [0, 360), roll and pitch in [-180, 180]. Roll is
        NaN where gravity is not finite, pitch where it is zero or not finite.
    """
    return _blocks(down, mag, True, frame, out)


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


def horizontal_axes(down: np.ndarray):
    """The axes of :func:`horizontal_field` in body axes, each shape (N, 3): unit down, the horizontal
    projection of body +x, and the horizontal direction 90 deg clockwise from it (``down`` in any units)."""
    d = _unit(np.atleast_2d(np.asarray(down, float)))
    x = np.array([1.0, 0.0, 0.0])
    fx = _unit(x - d[:, :1] * d)        # body x projected on the horizontal
    fy = np.cross(d, fx)                # 90 deg clockwise from fx seen from above
    return d, fx, fy


def horizontal_field(down: np.ndarray, mag: np.ndarray, frame=None):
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
    frame : tuple, optional
        ``horizontal_axes(down)``, where several fields are taken on the same gravity.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        ``[hx, hy, hz]`` in the units of ``mag``.
    """
    d, fx, fy = horizontal_axes(down) if frame is None else frame
    m = np.atleast_2d(np.asarray(mag, float))
    return np.stack([np.einsum("ij,ij->i", m, fx), np.einsum("ij,ij->i", m, fy),
                     np.einsum("ij,ij->i", m, d)], axis=1)
