"""BROAD's orientation error metric (Laidig et al., *Data* 6(7):72, 2021).

Both orientations are body-to-earth quaternions in the same earth frame
with a vertical z axis. The error quaternion lives in the earth frame::

    q_err = q_est ⊗ q_ref*

Its total angle is ``2 acos(|w|)``. It is split into a rotation about the
vertical followed by the rest, ``q_err = q_z(h) ⊗ q_incl``: ``h``, the
heading error, is ``2 atan2(z, w)`` wrapped to (-180, 180]; the
inclination error is the angle of ``q_incl``, ``2 acos(sqrt(w² + z²))``.
Each is summarised as the RMS over the samples of the ``movement`` mask.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .quaternion import conjugate, multiply


def error_angles_deg(q_est: np.ndarray, q_ref: np.ndarray):
    """Per-sample heading, inclination and total error, degrees.

    Parameters
    ----------
    q_est, q_ref : numpy.ndarray, shape (N, 4)
        Body-to-earth unit quaternions, scalar first, same earth frame (z vertical).

    Returns
    -------
    heading, inclination, total : numpy.ndarray, shape (N,)
        Heading error in (-180, 180]; the other two in [0, 180]. NaN where
        either quaternion is NaN.
    """
    e = multiply(q_est, conjugate(q_ref))
    e = e / np.linalg.norm(e, axis=-1, keepdims=True)
    w, z = e[..., 0], e[..., 3]
    h = 2.0 * np.arctan2(z, w)
    h = np.where(h > np.pi, h - 2 * np.pi, h)
    h = np.where(h <= -np.pi, h + 2 * np.pi, h)
    incl = 2.0 * np.arccos(np.clip(np.hypot(w, z), 0.0, 1.0))
    total = 2.0 * np.arccos(np.clip(np.abs(w), 0.0, 1.0))
    return np.degrees(h), np.degrees(incl), np.degrees(total)


@dataclass
class OrientationError:
    """RMS errors over the scored samples, degrees, and how many samples were scored."""

    heading_rms_deg: float
    inclination_rms_deg: float
    total_rms_deg: float
    samples: int


def orientation_error(q_est: np.ndarray, q_ref: np.ndarray, mask: np.ndarray | None = None) -> OrientationError:
    """BROAD's RMS heading, inclination and total errors over ``mask``.

    Parameters
    ----------
    q_est, q_ref : numpy.ndarray, shape (N, 4)
        Body-to-earth quaternions, scalar first, same earth frame.
    mask : numpy.ndarray of bool, shape (N,), optional
        Samples to score (BROAD: the ``movement`` column); samples where
        either quaternion is NaN are left out as well.
    """
    h, i, t = error_angles_deg(q_est, q_ref)
    ok = np.isfinite(h) & np.isfinite(t)
    if mask is not None:
        ok &= np.asarray(mask, bool)
    n = int(ok.sum())
    if n == 0:
        return OrientationError(float("nan"), float("nan"), float("nan"), 0)

    def rms(x):
        return float(np.sqrt(np.mean(x[ok] ** 2)))

    return OrientationError(rms(h), rms(i), rms(t), n)
