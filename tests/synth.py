"""Synthetic IMU data with known truth, shared by tests."""
from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation


def earth_field(field_g: float = 0.5, inclination_deg: float = 60.0) -> np.ndarray:
    """Field in NED, Gauss, pointing north and down by the inclination."""
    i = np.radians(inclination_deg)
    return np.array([field_g * np.cos(i), 0.0, field_g * np.sin(i)])


def attitudes(n: int, seed: int = 0, max_tilt_deg: float | None = None) -> Rotation:
    """Random body-to-NED rotations (uniform heading; tilt optionally limited)."""
    rng = np.random.default_rng(seed)
    if max_tilt_deg is None:
        return Rotation.random(n, random_state=seed)
    yaw = rng.uniform(-180, 180, n)
    pitch = rng.uniform(-max_tilt_deg, max_tilt_deg, n)
    roll = rng.uniform(-max_tilt_deg, max_tilt_deg, n)
    return Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]), degrees=True)


def body_samples(rot: Rotation, field_g=0.5, inclination_deg=60.0):
    """(down, field) in body FRD axes for body-to-NED rotations ``rot``."""
    down = rot.inv().apply([0.0, 0.0, 1.0])
    mag = rot.inv().apply(earth_field(field_g, inclination_deg))
    return down, mag


def true_heading_deg(rot: Rotation) -> np.ndarray:
    """Heading of body +x projected on the horizontal, degrees clockwise from north."""
    x = rot.apply([1.0, 0.0, 0.0])
    return np.degrees(np.arctan2(x[:, 1], x[:, 0])) % 360.0


def distort(mag: np.ndarray, soft: np.ndarray, offset: np.ndarray, noise_g: float = 0.0, seed: int = 1):
    """Raw readings ``soft @ m + offset + noise``; the true calibration is M = soft^-1, b = offset."""
    rng = np.random.default_rng(seed)
    return mag @ np.asarray(soft).T + offset + rng.normal(0.0, noise_g, mag.shape)


def bursty_log(n: int, pause_s: float = 0.06, ts: float = 0.001):
    """``t, down, mag, gyro`` of a log that arrives in bursts: ``n`` rows (``n`` even) at steps ``ts, pause_s,
    ts, ...`` seconds (the median ``ts``), turning at 20 deg/s about body z, level, in a 0.5 G field dipping 60 deg."""
    t = np.concatenate([[0.0], np.cumsum(np.where(np.arange(n - 1) % 2 == 0, ts, pause_s))])
    yaw, dip = np.radians(20.0) * t, np.radians(60.0)
    mag = 0.5 * np.column_stack([np.cos(dip) * np.cos(yaw), -np.cos(dip) * np.sin(yaw), np.full(n, np.sin(dip))])
    return t, np.tile([0.0, 0.0, 1.0], (n, 1)), mag, np.tile([0.0, 0.0, np.radians(20.0)], (n, 1))


def count_filter_rows(mode: str, set_attr=setattr) -> list:
    """The rows of each run the fusion filter is fed, counted from now on: a list that each run appends to.

    ``mode`` is fuse()'s (``offline``: ``vqf.offlineVQF``; ``online``: ``vqf.VQF.updateBatch``, through a
    stand-in since VQF's type is immutable). ``set_attr`` replaces the attribute: ``monkeypatch.setattr`` in a
    test (undone after it), ``setattr`` in a script.
    """
    import vqf

    fed = []
    if mode == "offline":
        orig = vqf.offlineVQF
        set_attr(vqf, "offlineVQF", lambda g, *a: (fed.append(len(g)), orig(g, *a))[1])
    else:
        cls = vqf.VQF

        class Counted:
            def __init__(self, *a, **k):
                self._f = cls(*a, **k)

            def updateBatch(self, g, *a):
                fed.append(len(g))
                return self._f.updateBatch(g, *a)

        set_attr(vqf, "VQF", Counted)
    return fed
