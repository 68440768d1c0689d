"""Compare headings with a reference: quasi-static gating and circular error statistics."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def wrap180(deg: np.ndarray) -> np.ndarray:
    """Wrap angles to [-180, 180) degrees."""
    return (np.asarray(deg, float) + 180.0) % 360.0 - 180.0


def quasi_static(down: np.ndarray, gyro: np.ndarray | None = None, accel_tol_g: float = 0.02,
                 gyro_tol_rad_s: float = 1.0) -> np.ndarray:
    """Samples where the accelerometer measures gravity alone (to within tolerances).

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction from the accelerometer, g.
    gyro : numpy.ndarray, shape (N, 3), optional
        Body rates, rad/s; fast rotation is excluded when given.
    accel_tol_g : float
        Allowed deviation of ``|a|`` from 1 g, g.
    gyro_tol_rad_s : float
        Allowed rotation rate, rad/s.
    """
    ok = np.abs(np.linalg.norm(down, axis=1) - 1.0) < accel_tol_g
    if gyro is not None:
        ok &= np.linalg.norm(gyro, axis=1) < gyro_tol_rad_s
    return ok


@dataclass
class HeadingError:
    """Heading error statistics, degrees.

    ``offset`` is the circular mean of (estimate - reference); ``rms`` is the
    RMS after removing it; ``rms_raw`` without removing it.
    """

    n: int
    offset: float
    rms: float
    rms_raw: float
    p95: float

    def line(self) -> str:
        return (f"{self.n} samples: RMS {self.rms:.2f} deg after removing a constant offset of "
                f"{self.offset:+.2f} deg (RMS {self.rms_raw:.2f} deg without removing it), 95th percentile "
                f"{self.p95:.2f} deg")


def heading_error(estimate_deg: np.ndarray, reference_deg: np.ndarray,
                  mask: np.ndarray | None = None) -> HeadingError:
    """Error of ``estimate_deg`` against ``reference_deg`` where both are finite (and ``mask``)."""
    e = wrap180(np.asarray(estimate_deg, float) - np.asarray(reference_deg, float))
    ok = np.isfinite(e) if mask is None else (np.isfinite(e) & mask)
    e = e[ok]
    if e.size == 0:
        return HeadingError(0, float("nan"), float("nan"), float("nan"), float("nan"))
    off = float(np.degrees(np.angle(np.mean(np.exp(1j * np.radians(e))))))
    r = wrap180(e - off)
    return HeadingError(int(e.size), off, float(np.sqrt(np.mean(r ** 2))),
                        float(np.sqrt(np.mean(e ** 2))), float(np.percentile(np.abs(r), 95)))


def x_axis_elevation_deg(quat_wxyz: np.ndarray, up_is_z: bool = True) -> np.ndarray:
    """Elevation of body +x above the reference horizontal, from scalar-first quaternions.

    The quaternions rotate body vectors into a reference frame whose z is up
    (ENU) when ``up_is_z``, else down (NED).
    """
    from scipy.spatial.transform import Rotation

    q = np.asarray(quat_wxyz, float)
    out = np.full(len(q), np.nan)
    ok = np.all(np.isfinite(q), axis=1)
    if ok.any():
        x = Rotation.from_quat(q[ok][:, [1, 2, 3, 0]]).apply([1.0, 0.0, 0.0])
        out[ok] = np.degrees(np.arcsin(np.clip(x[:, 2] if up_is_z else -x[:, 2], -1, 1)))
    return out
