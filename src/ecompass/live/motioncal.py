"""MotionCal's four quality numbers, so users can compare with the tool they know.

Computed on the calibrated field of the live buffer (Gauss, any scale):

- gaps: percentage of the 100 equal-area regions of the sphere with no sample;
- variance: standard deviation of ``|m_cal|``, percent of its mean;
- wobble: distance of the mean calibrated vector from the origin, percent of
  the mean ``|m_cal|`` (a cloud that is not centred on the sphere);
- fit error: RMS of ``|m_cal|^2 - B^2`` over ``2 B^2``, percent, with ``B`` the
  mean ``|m_cal|`` (the algebraic residual of the NXP ellipsoid fit).

MotionCal enables "Send Cal" when gaps < 15, variance < 4.5, wobble < 4 and
fit error < 5.
"""
from __future__ import annotations

import numpy as np

from ..coverage import coverage_pct

#: MotionCal's pass limits, percent.
LIMITS = {"gaps": 15.0, "variance": 4.5, "wobble": 4.0, "fit_error": 5.0}


def motioncal_numbers(mag_cal: np.ndarray) -> dict:
    """Gaps, variance, wobble and fit error, percent, and whether MotionCal would pass them.

    Parameters
    ----------
    mag_cal : numpy.ndarray, shape (N, 3)
        Calibrated field, Gauss (any common scale).
    """
    v = np.asarray(mag_cal, float)
    v = v[np.all(np.isfinite(v), axis=1)]
    if len(v) < 2:
        return {"gaps": 100.0, "variance": float("nan"), "wobble": float("nan"), "fit_error": float("nan"),
                "passes": False}
    r = np.linalg.norm(v, axis=1)
    b = float(r.mean())
    out = {
        "gaps": 100.0 - coverage_pct(v),
        "variance": float(100.0 * r.std() / b),
        "wobble": float(100.0 * np.linalg.norm(v.mean(axis=0)) / b),
        "fit_error": float(100.0 * np.sqrt(np.mean((r ** 2 - b ** 2) ** 2)) / (2 * b ** 2)),
    }
    out["passes"] = all(out[k] < lim for k, lim in LIMITS.items())
    return out
