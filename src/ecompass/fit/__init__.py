"""Fit a magnetometer calibration ``m_cal = M (m_raw - b)``.

Models
------
``auto``      (default) the parameters the data can determine: see :mod:`.select`.
``offset``    sphere: hard iron and field strength (4 parameters).
``diagonal``  axis-aligned ellipsoid (7).
``full``      symmetric soft iron plus offset (10).
``2d``        level turns only: a robust ellipse fit to the tilt-compensated
              horizontal field; the z offset from ``--inclination`` or
              ``--field`` when given, else from the tilts if they determine it.
``note-2d``   the application note's own 2-D method (extremes of single samples).

Alignment (``align``): a magnetometer-to-accelerometer rotation, so
``M = R S``; ``auto`` keeps it only where it lowers the held-out spread of
the dip angle (3-D models).

Estimation: a reweighted algebraic fit over all samples (streamed in
chunks) starts a robust geometric fit of the field magnitude and the dip
angle (:mod:`.geometric`) on at most :data:`MAX_FIT` samples thinned evenly
in time (enough that the parameter uncertainty is far below the noise);
the residual and rejection count are then streamed over all samples.
"""
from __future__ import annotations

import importlib

# Each public name and the module it lives in, loaded on first use: a command that needs one
# small part of the fit (``inspect`` takes :mod:`.static`) does not load all of it.
_WHERE = {
    "ALIGN": "engine", "MIN_AZIMUTH_DEG": "engine", "MIN_SAMPLES": "engine", "MODELS": "engine",
    "PLANAR_TILT_DEG": "engine", "REFUSE_DEG": "engine", "fit_calibration": "engine",
    "Z_DETERMINED_DEG": "fit2d", "MIN_STATIC": "fit3d", "ROTATION_CHI2": "fit3d",
    "residual_pct": "residual", "CalibrationRefused": "result", "FitResult": "result",
    "MAX_FIT": "samples", "thin_rows": "samples", "valid_rows": "samples",
}

__all__ = ["ALIGN", "MAX_FIT", "MIN_AZIMUTH_DEG", "MIN_SAMPLES", "MIN_STATIC", "MODELS", "PLANAR_TILT_DEG",
           "REFUSE_DEG", "ROTATION_CHI2", "Z_DETERMINED_DEG", "CalibrationRefused", "FitResult",
           "fit_calibration", "residual_pct", "thin_rows", "valid_rows"]


def __getattr__(name: str):
    where = _WHERE.get(name)
    if where is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{where}"), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))
