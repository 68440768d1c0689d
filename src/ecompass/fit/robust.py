"""Robust statistics for the fits: scale estimates, weights, streamed IRLS.

A disturbed sample (a magnet passing, a motor current) has a residual tens
of times the noise, so one of them moves a least-squares fit. These helpers
estimate the noise scale without being moved by such samples, and turn
residuals into weights for iteratively reweighted least squares.
"""
from __future__ import annotations

import numpy as np

from .ellipsoid import CHUNK, design, n_coefficients, quadric_to_calibration, sqrt_spd

#: MAD of a unit normal distribution.
MAD_TO_SIGMA = 1.4826
#: Samples whose residual exceeds this many robust standard deviations are rejected.
REJECT_SIGMA = 4.5


def mad_sigma(r: np.ndarray) -> float:
    """Robust standard deviation: 1.4826 x median absolute deviation from the median.

    Parameters
    ----------
    r : numpy.ndarray
        Residuals, any units; non-finite values are ignored.

    Returns
    -------
    float
        Standard deviation in the units of ``r`` (0 for fewer than 2 values).
    """
    r = np.asarray(r, float)
    r = r[np.isfinite(r)]
    if r.size < 2:
        return 0.0
    return float(MAD_TO_SIGMA * np.median(np.abs(r - np.median(r))))


def tukey_weights(u: np.ndarray, c: float = 4.685) -> np.ndarray:
    """Tukey biweight for residuals ``u`` in units of the robust standard deviation."""
    u = np.abs(np.asarray(u, float)) / c
    return np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)


def robust_algebraic_fit(mag: np.ndarray, model: str = "full", iterations: int = 2):
    """Algebraic quadric fit, reweighted so disturbed samples lose their pull.

    Each pass streams over the samples in chunks, accumulating a weighted
    scatter matrix (memory does not grow with the number of samples). The
    weights are Tukey's biweight of each sample's algebraic residual under
    the previous pass's quadric, in units of its robust standard deviation
    (estimated on a thinned subset).

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss.
    model : {"offset", "diagonal", "full"}
    iterations : int
        Reweighting passes after the first, unweighted one.

    Returns
    -------
    (offset, matrix) or None
        Offset (Gauss) and symmetric ``M`` normalising the fitted surface to
        radius 1 (1/Gauss); ``None`` if the data do not define an ellipsoid
        of that model.
    """
    mag = np.asarray(mag, float)
    step = max(1, len(mag) // 20000)
    centre = np.median(mag[::step], axis=0)
    scale = float(np.median(np.linalg.norm(mag[::step] - centre, axis=1))) or 1.0
    v = None
    sig = None
    best = None
    for it in range(iterations + 1):
        k = n_coefficients(model)
        s = np.zeros((k, k))
        for i in range(0, len(mag), CHUNK):
            d = design((mag[i:i + CHUNK] - centre) / scale, model)
            if v is not None:
                w = tukey_weights((d @ v) / sig)
                s += (d * w[:, None]).T @ d
            else:
                s += d.T @ d
        vals, vecs = np.linalg.eigh(s)
        v = vecs[:, 0]
        out = quadric_to_calibration(v, model)
        if out is None:
            break
        best = out
        ra = design((mag[::step] - centre) / scale, model) @ v
        sig = mad_sigma(ra - np.median(ra))
        if sig <= 0:
            break
    if best is None:
        return None
    b, q = best
    return centre + scale * b, sqrt_spd(q) / scale
