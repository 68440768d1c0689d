"""Synthetic magnetometer and accelerometer data with a known calibration.

Used by the benchmark (``bench/accuracy.py``) and the tests: every scenario
has a true calibration, so a fitted one can be scored by the heading error it
leaves on a separate test set, against the error the *true* calibration
leaves on the same noisy samples (the noise floor).

Frames: body axes are x forward, y right, z down (FRD); the reference frame
is NED. ``down`` is the gravity direction in body axes (g), as produced by
:func:`ecompass.normalise.normalise`.

The raw reading is ``m_raw = A (R_mis h) + b + noise`` where ``h`` is the
field in the accelerometer's body axes, ``R_mis`` a magnetometer-to-
accelerometer misalignment and ``A`` the soft iron. The true calibration
``m_cal = M (m_raw - b)`` is therefore ``M = R_mis^T A^-1``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation


@dataclass
class Truth:
    """The true distortion and field of a synthetic data set.

    Attributes
    ----------
    offset : numpy.ndarray, shape (3,)
        Hard iron ``b``, Gauss.
    soft : numpy.ndarray, shape (3, 3)
        Soft iron ``A`` (raw = A h + b), dimensionless.
    misalignment : numpy.ndarray, shape (3, 3)
        Rotation from accelerometer to magnetometer axes.
    field : float
        Field strength, Gauss.
    inclination_deg : float
        Inclination, degrees, positive down.
    """

    offset: np.ndarray
    soft: np.ndarray
    misalignment: np.ndarray
    field: float
    inclination_deg: float

    @property
    def matrix(self) -> np.ndarray:
        """The true calibration matrix ``M = R_mis^T A^-1``."""
        return self.misalignment.T @ np.linalg.inv(self.soft)

    def field_ned(self) -> np.ndarray:
        """Field vector in NED, Gauss."""
        i = np.radians(self.inclination_deg)
        return self.field * np.array([np.cos(i), 0.0, np.sin(i)])


def soft_iron(spread: float, seed: int = 0, planar: bool = False) -> np.ndarray:
    """A symmetric soft-iron matrix with principal gains ``1 +/- spread``.

    Parameters
    ----------
    spread : float
        Largest relative deviation of a principal gain from 1 (0.05 = 5 %).
    seed : int
        Random seed for the principal axes.
    planar : bool
        If true, the distortion acts only in the body x-y plane and keeps its
        area (gains ``g`` and ``1/g``), with z untouched.
    """
    rng = np.random.default_rng(seed)
    if planar:
        g = 1.0 + spread
        a = rng.uniform(0, np.pi)
        r = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        out = np.eye(3)
        out[:2, :2] = r @ np.diag([g, 1.0 / g]) @ r.T
        return out
    gains = 1.0 + spread * np.array([1.0, -0.6, 0.3])
    r = Rotation.random(random_state=seed).as_matrix()
    return r @ np.diag(gains) @ r.T


def rotation_deg(angle_deg: float, seed: int = 0) -> np.ndarray:
    """A rotation by ``angle_deg`` about a random axis."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return Rotation.from_rotvec(np.radians(angle_deg) * axis).as_matrix()


# ---------------------------------------------------------------- attitudes


def attitudes_sphere(n: int, rng) -> Rotation:
    """Uniformly random body-to-NED rotations (full-sphere calibration)."""
    return Rotation.random(n, random_state=rng)


def attitudes_tilt(n: int, rng, max_roll_deg: float, max_pitch_deg: float | None = None,
                   min_tilt_deg: float = 0.0) -> Rotation:
    """Uniform heading, roll and pitch uniform within limits (degrees)."""
    max_pitch_deg = max_roll_deg if max_pitch_deg is None else max_pitch_deg
    yaw = rng.uniform(-180, 180, n)
    roll = rng.uniform(-max_roll_deg, max_roll_deg, n)
    pitch = rng.uniform(-max_pitch_deg, max_pitch_deg, n)
    return Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]), degrees=True)


def attitudes_test(n: int, rng, max_tilt_deg: float = 60.0) -> Rotation:
    """Test attitudes: uniform heading, tilt uniform in [0, max] in a random direction."""
    yaw = Rotation.from_euler("Z", rng.uniform(-180, 180, n)[:, None], degrees=True)
    tilt = np.radians(rng.uniform(0.0, max_tilt_deg, n))
    az = rng.uniform(0, 2 * np.pi, n)
    tilt_rot = Rotation.from_rotvec(tilt[:, None] * np.column_stack([np.cos(az), np.sin(az), np.zeros(n)]))
    return yaw * tilt_rot


def attitudes_walk(n: int, rng, rate_hz: float = 100.0, rms_rate: float = 1.2,
                   corr_s: float = 1.0) -> Rotation:
    """A smooth random walk: body rates from an Ornstein-Uhlenbeck process.

    Parameters
    ----------
    n : int
        Samples.
    rate_hz : float
        Sample rate, Hz.
    rms_rate : float
        RMS body rate per axis, rad/s.
    corr_s : float
        Correlation time of the body rates, s.
    """
    dt = 1.0 / rate_hz
    a = np.exp(-dt / corr_s)
    w = np.zeros((n, 3))
    e = rng.normal(size=(n, 3)) * rms_rate * np.sqrt(1 - a * a)
    w[0] = rng.normal(size=3) * rms_rate
    for i in range(1, n):
        w[i] = a * w[i - 1] + e[i]
    steps = Rotation.from_rotvec(w * dt)
    q = [Rotation.random(random_state=rng)]
    for i in range(1, n):
        q.append(q[-1] * steps[i])
    return Rotation.concatenate(q)


def attitudes_level(n: int, rng, max_tilt_deg: float = 3.0, turns: float = 3.0) -> Rotation:
    """A level vehicle: several full turns with roll and pitch within ``max_tilt_deg``."""
    s = np.linspace(0, 1, n)
    yaw = 360.0 * turns * s + 20.0 * np.sin(2 * np.pi * 5 * s) + rng.uniform(0, 360)
    roll = np.zeros(n)
    pitch = np.zeros(n)
    for k in range(1, 6):       # smooth random roll and pitch
        roll += rng.normal() * np.sin(2 * np.pi * (k * 3 * s + rng.uniform()))
        pitch += rng.normal() * np.sin(2 * np.pi * (k * 3 * s + rng.uniform()))
    roll *= max_tilt_deg / max(np.max(np.abs(roll)), 1e-9)
    pitch *= max_tilt_deg / max(np.max(np.abs(pitch)), 1e-9)
    return Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]), degrees=True)


# ---------------------------------------------------------------- samples


def true_heading_deg(rot: Rotation) -> np.ndarray:
    """Heading of body +x, degrees clockwise from north, in [0, 360)."""
    x = rot.apply([1.0, 0.0, 0.0])
    return np.degrees(np.arctan2(x[:, 1], x[:, 0])) % 360.0


def samples(rot: Rotation, truth: Truth, rng, mag_noise: float = 0.002, accel_noise: float = 0.003,
            outlier_frac: float = 0.0, outlier_range=(0.05, 0.3)):
    """Noisy body-frame ``down`` (g) and raw field (Gauss) for attitudes ``rot``.

    Parameters
    ----------
    rot : scipy.spatial.transform.Rotation
        Body-to-NED attitudes.
    truth : Truth
    rng : numpy.random.Generator
    mag_noise : float
        Magnetometer noise per axis, Gauss (standard deviation).
    accel_noise : float
        Accelerometer noise per axis, g.
    outlier_frac : float
        Fraction of samples given a disturbance (a passing magnet).
    outlier_range : tuple of float
        Disturbance magnitude range, Gauss; random direction.

    Returns
    -------
    down : numpy.ndarray, shape (N, 3)
    raw : numpy.ndarray, shape (N, 3)
    is_outlier : numpy.ndarray of bool, shape (N,)
    """
    n = len(rot)
    inv = rot.inv()
    down = inv.apply([0.0, 0.0, 1.0]) + rng.normal(0, accel_noise, (n, 3))
    h = inv.apply(truth.field_ned())
    raw = (h @ truth.misalignment.T) @ truth.soft.T + truth.offset + rng.normal(0, mag_noise, (n, 3))
    bad = np.zeros(n, bool)
    if outlier_frac > 0:
        k = rng.choice(n, int(round(outlier_frac * n)), replace=False)
        d = rng.normal(size=(len(k), 3))
        d *= (rng.uniform(*outlier_range, len(k)) / np.linalg.norm(d, axis=1))[:, None]
        raw[k] += d
        bad[k] = True
    return down, raw, bad
