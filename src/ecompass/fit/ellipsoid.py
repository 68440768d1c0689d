"""Algebraic (linear) sphere, axis-aligned and full ellipsoid fits.

Each fit accumulates a small scatter matrix over chunks of samples, so memory
does not grow with the number of samples. The samples are shifted and scaled
first (by a rough centre and radius) to keep the normal equations well
conditioned; the result is mapped back to the caller's units.
"""
from __future__ import annotations

import numpy as np

CHUNK = 65536


def _design(x: np.ndarray, model: str) -> np.ndarray:
    """Rows of the quadric design matrix for ``model`` on (shifted, scaled) samples."""
    a, b, c = x[:, 0], x[:, 1], x[:, 2]
    one = np.ones_like(a)
    if model == "offset":
        return np.column_stack([a * a + b * b + c * c, a, b, c, one])
    if model == "diagonal":
        return np.column_stack([a * a, b * b, c * c, a, b, c, one])
    return np.column_stack([a * a, b * b, c * c, 2 * a * b, 2 * a * c, 2 * b * c, a, b, c, one])


def scatter(x: np.ndarray, model: str, weights: np.ndarray | None = None) -> np.ndarray:
    """``D^T W D`` for the quadric design ``D``, accumulated in chunks."""
    k = {"offset": 5, "diagonal": 7}.get(model, 10)
    s = np.zeros((k, k))
    for i in range(0, len(x), CHUNK):
        d = _design(x[i:i + CHUNK], model)
        if weights is not None:
            s += (d * weights[i:i + CHUNK, None]).T @ d
        else:
            s += d.T @ d
    return s


def quadric_to_calibration(v: np.ndarray, model: str):
    """Turn quadric coefficients into ``(offset, Q)`` with ``(m-b)^T Q (m-b) = 1``.

    Returns ``None`` when the quadric is not an ellipsoid.
    """
    if model == "offset":
        a = np.eye(3) * v[0]
        g = v[1:4]
        c = v[4]
    elif model == "diagonal":
        a = np.diag(v[:3])
        g = v[3:6]
        c = v[6]
    else:
        a = np.array([[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]])
        g = v[6:9]
        c = v[9]
    # x^T A x + g^T x + c = 0  ->  (x-b)^T A (x-b) = b^T A b - c with b = -A^-1 g / 2
    try:
        b = -0.5 * np.linalg.solve(a, g)
    except np.linalg.LinAlgError:
        return None
    k = b @ a @ b - c
    q = a / k
    w = np.linalg.eigvalsh(q)
    if not np.all(np.isfinite(w)) or w.min() <= 0:
        return None
    return b, q


def algebraic_fit(mag: np.ndarray, model: str = "full", weights: np.ndarray | None = None):
    """Linear least-squares quadric fit.

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Raw field samples, Gauss.
    model : {"offset", "diagonal", "full"}
        Sphere (4 parameters), axis-aligned ellipsoid (7) or general (10).
    weights : numpy.ndarray, shape (N,), optional
        Per-sample weights (for iterative reweighting).

    Returns
    -------
    (offset, Q) or None
        ``offset`` in Gauss and ``Q`` (1/Gauss^2) such that
        ``(m - offset)^T Q (m - offset) = 1`` on the fitted surface; ``None``
        if the data do not define an ellipsoid of this model.
    """
    mag = np.asarray(mag, float)
    centre = np.median(mag, axis=0)
    scale = float(np.median(np.linalg.norm(mag - centre, axis=1))) or 1.0
    x = (mag - centre) / scale
    s = scatter(x, model, weights)
    # The smallest eigenvector of the scatter minimises |D v| with |v| = 1.
    w, vec = np.linalg.eigh(s)
    v = vec[:, 0]
    out = quadric_to_calibration(v, model)
    if out is None:
        return None
    b, q = out
    return centre + scale * b, q / scale ** 2


def sqrt_spd(q: np.ndarray) -> np.ndarray:
    """Symmetric square root of a symmetric positive-definite matrix."""
    w, v = np.linalg.eigh(q)
    return (v * np.sqrt(w)) @ v.T


def unit_determinant(q: np.ndarray):
    """From ``Q`` give ``(M, field)``: ``M`` symmetric with det 1, ``|M(m-b)| = field``.

    As in MATLAB ``magcal``, ``field`` is then the geometric mean of the
    ellipsoid's semi-axes.
    """
    r = sqrt_spd(q)
    s = np.linalg.det(r) ** (-1.0 / 3.0)
    return r * s, s
