"""Fit a magnetometer calibration ``m_cal = M (m_raw - b)``.

Models
------
``offset``    sphere: hard iron only (4 parameters).
``diagonal``  axis-aligned ellipsoid (7).
``full``      symmetric soft iron plus offset (10).
``2d``        the application note's planar method (level turns only).

Each 3-D model starts from an algebraic solution (:mod:`.ellipsoid`) and is
refined on the geometric residual ``|m_cal| - B`` (:mod:`.geometric`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..apply import apply_calibration
from ..errors import UserError
from .ellipsoid import algebraic_fit, unit_determinant
from .geometric import geometric_fit
from .planar import note_2d_fit

MODELS = ("offset", "diagonal", "full", "2d")
MIN_SAMPLES = {"offset": 4, "diagonal": 7, "full": 10, "2d": 3}


@dataclass
class FitResult:
    """A fitted calibration and the numbers that describe it.

    Attributes
    ----------
    model : str
    offset : numpy.ndarray, shape (3,)
        Hard iron ``b``, Gauss.
    matrix : numpy.ndarray, shape (3, 3)
        ``M``; det 1 unless a field strength was given, in which case
        ``|m_cal|`` is that field.
    field_strength : float
        Mean ``|m_cal|``, Gauss.
    residual_pct : float
        RMS of ``(|m_cal| - mean) / mean``, percent.
    residual_before_pct : float
        The same for the raw field.
    samples : int
        Samples used.
    details : dict
        Model-specific values (for ``2d``: ``x_offset``, ``theta`` ...).
    """

    model: str
    offset: np.ndarray
    matrix: np.ndarray
    field_strength: float
    residual_pct: float
    residual_before_pct: float
    samples: int
    rejected: int = 0
    details: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)


def residual_pct(m: np.ndarray) -> float:
    """RMS of ``(|m| - mean|m|)`` relative to ``mean|m|``, percent."""
    n = np.linalg.norm(m, axis=1)
    mean = n.mean()
    return float(100.0 * np.sqrt(np.mean((n - mean) ** 2)) / mean)


def valid_rows(down: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Rows with finite, non-zero gravity and field."""
    ok = np.all(np.isfinite(down), axis=1) & np.all(np.isfinite(mag), axis=1)
    ok &= np.linalg.norm(mag, axis=1) > 0
    ok &= np.linalg.norm(down, axis=1) > 0
    return ok


def fit_calibration(down: np.ndarray, mag: np.ndarray, model: str = "full",
                    field_strength: float | None = None) -> FitResult:
    """Fit a calibration of the given model.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g (used by ``2d``).
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss, body axes.
    model : {"offset", "diagonal", "full", "2d"}
    field_strength : float, optional
        Known field, Gauss; scales ``M`` so ``|m_cal|`` equals it.

    Returns
    -------
    FitResult
    """
    if model not in MODELS:
        raise UserError(f"--model {model!r}: use one of {'|'.join(MODELS)}")
    ok = valid_rows(down, mag)
    down, mag = down[ok], mag[ok]
    if len(mag) < MIN_SAMPLES[model] * 3:
        raise UserError(f"only {len(mag)} usable samples: the {model} model needs at least "
                        f"{MIN_SAMPLES[model] * 3}; record more motion")
    details = {}
    if model == "2d":
        b, m, details = note_2d_fit(down, mag)
    else:
        init = algebraic_fit(mag, model)
        if init is None:
            raise UserError(f"the samples do not define an ellipsoid for the {model} model; "
                            "rotate the sensor through more orientations (coverage is too poor)")
        b, q = init
        m, _ = unit_determinant(q)
        b, m, _, _ = geometric_fit(mag, b, m, model)
        if model != "offset":
            m = m / np.linalg.det(m) ** (1.0 / 3.0)
    cal = apply_calibration(mag, b, m)
    if field_strength:
        m = m * field_strength / np.linalg.norm(cal, axis=1).mean()
        cal = apply_calibration(mag, b, m)
    return FitResult(model=model, offset=np.asarray(b, float), matrix=np.asarray(m, float),
                     field_strength=float(np.linalg.norm(cal, axis=1).mean()),
                     residual_pct=residual_pct(cal), residual_before_pct=residual_pct(mag),
                     samples=int(len(mag)), details=details)
