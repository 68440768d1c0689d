"""What a fit returns (:class:`FitResult`) or raises (:class:`CalibrationRefused`),
and the output form of the matrix ``M``."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from .geometric import GeometricFit


class CalibrationRefused(UserError):
    """The data cannot support the calibration asked for.

    Attributes
    ----------
    reasons : list of str
        One line per reason, each naming the cause and the motion to add.
    """

    def __init__(self, summary: str, reasons: list):
        self.summary = summary
        self.reasons = list(reasons)
        super().__init__(summary + (": " + "; ".join(self.reasons) if self.reasons else ""))


@dataclass
class FitResult:
    """A fitted calibration and the numbers that describe it.

    Attributes
    ----------
    model : str
        Model used (``offset``, ``diagonal``, ``full``, ``2d``, ``note-2d``).
    offset : numpy.ndarray, shape (3,)
        Hard iron ``b``, Gauss.
    matrix : numpy.ndarray, shape (3, 3)
        ``M`` (``R S`` when aligned); det 1 unless a field strength was
        given, in which case ``|m_cal|`` is that field; the identity for
        ``offset``.
    field_strength : float
        Mean ``|m_cal|``, Gauss.
    residual_pct : float
        RMS of ``(|m_cal| - mean) / mean`` over the inliers, percent.
    residual_before_pct : float
        The same for the raw field (all samples).
    samples : int
        Samples given (finite rows).
    rejected : int
        Samples rejected as disturbed (field magnitude beyond 4.5 robust
        standard deviations).
    aligned : bool
        Whether ``M`` includes an alignment rotation.
    details : dict
        Model-specific values and the selection record.
    quality : dict
        The quality report (:func:`ecompass.quality.assess`).
    """

    model: str
    offset: np.ndarray
    matrix: np.ndarray
    field_strength: float
    residual_pct: float
    residual_before_pct: float
    samples: int
    rejected: int = 0
    aligned: bool = False
    details: dict = field(default_factory=dict)
    quality: dict = field(default_factory=dict)
    fit: GeometricFit | None = None


def _final_matrix(m: np.ndarray, model: str, field_g: float | None):
    """Scale the normalised ``M`` (|M(m-b)| = 1) to the output convention."""
    if field_g:
        return m * field_g
    if model in ("none", "offset"):
        k = np.cbrt(abs(np.linalg.det(m)))
        return m / k          # the identity (times a rotation if aligned)
    return m / np.cbrt(abs(np.linalg.det(m)))


def _polar(m: np.ndarray):
    """``M = R S`` with ``R`` a rotation and ``S`` symmetric positive definite."""
    u, s, vt = np.linalg.svd(m)
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r, r.T @ m
