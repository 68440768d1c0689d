"""Algebraic (linear) quadric models: sphere, axis-aligned and general ellipsoid.

The fits themselves stream over the samples in chunks and accumulate a small
scatter matrix (:func:`ecompass.fit.robust.robust_algebraic_fit`), so memory
does not grow with the number of samples. The samples are shifted and scaled
first (by a rough centre and radius) to keep the scatter matrix well
conditioned; the result is mapped back to the caller's units.
"""
from __future__ import annotations

import numpy as np

#: Samples per chunk in the streamed stages.
CHUNK = 65536


def design(x: np.ndarray, model: str) -> np.ndarray:
    """Rows of the quadric design matrix for ``model`` on (shifted, scaled) samples.

    ``offset``: ``[|x|^2, x, y, z, 1]``; ``diagonal``: ``[x^2, y^2, z^2, x, y, z, 1]``;
    ``full``: ``[x^2, y^2, z^2, 2xy, 2xz, 2yz, x, y, z, 1]``.
    """
    a, b, c = x[:, 0], x[:, 1], x[:, 2]
    one = np.ones_like(a)
    if model == "offset":
        return np.column_stack([a * a + b * b + c * c, a, b, c, one])
    if model == "diagonal":
        return np.column_stack([a * a, b * b, c * c, a, b, c, one])
    return np.column_stack([a * a, b * b, c * c, 2 * a * b, 2 * a * c, 2 * b * c, a, b, c, one])


def n_coefficients(model: str) -> int:
    """Number of quadric coefficients of ``model``."""
    return {"offset": 5, "diagonal": 7}.get(model, 10)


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
    return quadric_centre(a, g, c)


def quadric_centre(a: np.ndarray, g: np.ndarray, c: float):
    """Centre and shape of the quadric ``x^T A x + g^T x + c = 0`` in any dimension.

    Returns ``(b, Q)`` with ``(x - b)^T Q (x - b) = 1``, or ``None`` when the
    quadric is not an ellipse or ellipsoid.
    """
    # (x-b)^T A (x-b) = b^T A b - c with b = -A^-1 g / 2
    try:
        b = -0.5 * np.linalg.solve(a, g)
    except np.linalg.LinAlgError:
        return None
    q = a / (b @ a @ b - c)
    w = np.linalg.eigvalsh(q)
    if not np.all(np.isfinite(w)) or w.min() <= 0:
        return None
    return b, q


def sqrt_spd(q: np.ndarray) -> np.ndarray:
    """Symmetric square root of a symmetric positive-definite matrix.

    For an ellipsoid ``(m-b)^T Q (m-b) = 1`` it is the symmetric ``M`` with
    ``|M (m - b)| = 1`` on the surface.
    """
    w, v = np.linalg.eigh(q)
    return (v * np.sqrt(w)) @ v.T
