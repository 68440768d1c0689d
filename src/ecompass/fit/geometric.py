"""Geometric refinement: minimise ``|M (m - b)| - B`` with scipy's least squares."""
from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

_IU = np.triu_indices(3)


def _unpack(p, model):
    b = p[:3]
    if model == "offset":
        m = np.eye(3)
    elif model == "diagonal":
        m = np.diag(p[3:6])
    else:
        m = np.zeros((3, 3))
        m[_IU] = p[3:9]
        m = m + m.T - np.diag(np.diag(m))
    return b, m


def _pack(b, m, model):
    if model == "offset":
        return np.asarray(b, float).copy()
    if model == "diagonal":
        return np.concatenate([b, np.diag(m)])
    return np.concatenate([b, m[_IU]])


def geometric_fit(mag: np.ndarray, offset: np.ndarray, matrix: np.ndarray, model: str = "full",
                  loss: str = "linear", f_scale: float = 1.0):
    """Refine ``(offset, matrix)`` on the geometric residual.

    The residual is ``|M (m - b)| - 1`` with ``M`` scaled so the initial
    field is 1; the scale is restored afterwards, so the returned matrix keeps
    the initial normalisation's *shape* and the field comes out of the fit.

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss.
    offset : array_like, shape (3,)
        Initial offset, Gauss.
    matrix : array_like, shape (3, 3)
        Initial symmetric matrix; ``|M (m - b)|`` should be near the field.
    model : {"offset", "diagonal", "full"}
    loss : str
        scipy ``least_squares`` loss (``"linear"``, ``"soft_l1"``, ``"huber"``, ``"cauchy"``).
    f_scale : float
        Residual scale at which a robust loss turns over, in units of the field.

    Returns
    -------
    offset : numpy.ndarray, shape (3,)
    matrix : numpy.ndarray, shape (3, 3)
        Symmetric; ``|M (m - b)| ~ 1`` (field-normalised), except for
        ``offset`` where ``M`` is the identity.
    jac_cov : numpy.ndarray
        Unscaled inverse of ``J^T J`` at the solution (multiply by the
        residual variance for a covariance).
    result : scipy.optimize.OptimizeResult
    """
    mag = np.asarray(mag, float)
    b0 = np.asarray(offset, float)
    m0 = np.asarray(matrix, float)
    r0 = np.median(np.linalg.norm((mag - b0) @ m0.T, axis=1))
    if model == "offset":
        scale = r0
        m0n = np.eye(3)
    else:
        m0n = m0 / r0
        scale = 1.0

    def resid(p):
        b, m = _unpack(p, model)
        v = (mag - b) @ m.T
        n = np.linalg.norm(v, axis=1)
        if model == "offset":
            return n / scale - 1.0
        return n - 1.0

    def jac(p):
        b, m = _unpack(p, model)
        d = mag - b
        v = d @ m.T
        n = np.linalg.norm(v, axis=1)
        u = v / np.where(n > 0, n, 1.0)[:, None]          # d|v|/dv
        jb = -(u @ m)                                      # d/db
        if model == "offset":
            return jb / scale
        if model == "diagonal":
            jm = u * d                                     # d|v|/dM_ii = u_i d_i
            return np.hstack([jb, jm])
        cols = []
        for i, j in zip(*_IU):
            if i == j:
                cols.append(u[:, i] * d[:, i])
            else:
                cols.append(u[:, i] * d[:, j] + u[:, j] * d[:, i])
        return np.hstack([jb, np.column_stack(cols)])

    p0 = _pack(b0, m0n, model)
    res = least_squares(resid, p0, jac=jac, loss=loss, f_scale=f_scale, method="trf", x_scale="jac")
    b, m = _unpack(res.x, model)
    if model == "offset":
        m = np.eye(3)   # the field is the sphere radius, |m - b|
    try:
        jtj_inv = np.linalg.pinv(res.jac.T @ res.jac)
    except np.linalg.LinAlgError:
        jtj_inv = np.full((len(res.x), len(res.x)), np.nan)
    return b, m, jtj_inv, res
