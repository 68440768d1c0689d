"""The bounded, spatially thinned sample buffer of the live engine.

As ArduPilot's onboard calibrator does, a new sample is kept only when it
lies at least a chord ``2 R sin(theta / 2)`` from every sample already kept
(``R`` the field radius in raw units), that is, at least ``theta`` away on
the sphere. ``theta`` defaults to a spacing at which ``capacity``
samples fill the sphere. ``R`` comes from the last calibration, or before
one from the median raw magnitude. When the buffer is full, a sample that
passes replaces the oldest sample of the most crowded equal-area region (as
seen from the centre estimate), so memory stays constant over a session of
any length while the coverage keeps improving.
"""
from __future__ import annotations

import numpy as np

from ..coverage import N_REGIONS, region_index

DEFAULT_CAPACITY = 400


#: Random sequential packing fills about 0.55 of the sphere with disks; with the spacing
#: 0.8 sqrt(4 pi / N) about 1.1 N samples fit, so the buffer fills and then refines.
PACKING = 0.8


def default_angle_deg(capacity: int) -> float:
    """Least angle between kept samples at which about ``capacity`` of them fill the sphere, degrees."""
    return float(np.degrees(PACKING * np.sqrt(4 * np.pi / capacity)))


class ThinnedBuffer:
    """Fixed-size arrays of kept samples (raw stream units).

    Parameters
    ----------
    capacity : int
        Samples kept at most.
    min_angle_deg : float, optional
        Least angle between kept samples on the sphere, degrees.

    Attributes
    ----------
    offered, kept, replaced : int
        Samples offered, accepted, and accepted in place of an older one.
    centre, radius : numpy.ndarray, float
        Sphere estimate in raw units (from :meth:`set_sphere`, else the mean and median magnitude).
    """

    def __init__(self, capacity: int = DEFAULT_CAPACITY, min_angle_deg: float | None = None):
        self.capacity = int(capacity)
        self.min_angle_deg = default_angle_deg(capacity) if min_angle_deg is None else float(min_angle_deg)
        self._chord = 2 * np.sin(np.radians(self.min_angle_deg) / 2)
        self.t = np.zeros(self.capacity)
        self.accel = np.zeros((self.capacity, 3))
        self.gyro = np.zeros((self.capacity, 3))
        self.mag = np.zeros((self.capacity, 3))
        self.order = np.zeros(self.capacity, dtype=np.int64)   # arrival number, for "oldest"
        self.n = 0
        self.offered = self.kept = self.replaced = 0
        self.centre: np.ndarray | None = None
        self.radius: float | None = None
        self._fitted = False

    def set_sphere(self, centre_raw: np.ndarray, radius_raw: float) -> None:
        """Use a calibration's hard iron and field radius (raw units) from now on."""
        self.centre = np.asarray(centre_raw, float)
        self.radius = float(radius_raw)
        self._fitted = True

    def _min_distance(self, mag_row) -> float:
        if self._fitted:
            r = self.radius
        else:
            r = float(np.median(np.linalg.norm(self.mag[:self.n], axis=1))) if self.n else \
                float(np.linalg.norm(mag_row))
        return r * self._chord

    def add(self, t, accel, gyro, mag) -> int:
        """Offer samples (arrays of rows); returns how many were kept."""
        t, accel, gyro, mag = (np.asarray(x, float) for x in (t, accel, gyro, mag))
        ok = np.all(np.isfinite(mag), axis=1) & np.all(np.isfinite(accel), axis=1)
        self.offered += len(t)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return 0
        dmin = self._min_distance(mag[idx[0]])
        if self.n:
            # Most samples of a slow motion are near a kept one: reject those in one step.
            near = _min_dist(mag[idx], self.mag[:self.n]) < dmin
            idx = idx[~near]
        kept = 0
        for i in idx:
            if self.n and _min_dist(mag[i:i + 1], self.mag[:self.n])[0] < dmin:
                continue
            if self.n < self.capacity:
                k = self.n
                self.n += 1
            else:
                k = self._victim()
                self.replaced += 1
            self.t[k], self.accel[k], self.gyro[k], self.mag[k] = t[i], accel[i], gyro[i], mag[i]
            self.order[k] = self.offered - len(t) + i + 1
            self.kept += 1
            kept += 1
        return kept

    def _victim(self) -> int:
        centre = self.centre if self._fitted else self.mag[:self.n].mean(axis=0)
        reg = region_index(self.mag[:self.n] - centre)
        counts = np.bincount(reg[reg >= 0], minlength=N_REGIONS)
        crowded = np.flatnonzero(reg == np.argmax(counts))
        return int(crowded[np.argmin(self.order[crowded])])

    def arrays(self):
        """Copies of the kept samples in arrival order: ``t, accel, gyro, mag``."""
        o = np.argsort(self.order[:self.n], kind="stable")
        return self.t[o].copy(), self.accel[o].copy(), self.gyro[o].copy(), self.mag[o].copy()


def _min_dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each row of ``a`` to the nearest row of ``b``."""
    d2 = (np.einsum("ij,ij->i", a, a)[:, None] - 2 * a @ b.T + np.einsum("ij,ij->i", b, b)[None, :])
    return np.sqrt(np.clip(d2.min(axis=1), 0, None))
