"""The Gauss-Newton path of scipy's trust-region least squares, without its per-call overhead.

``scipy.optimize.least_squares(method="trf", x_scale="jac")`` on an
unbounded problem takes, at every iteration, the Gauss-Newton step of the
column-scaled Jacobian whenever that step lies inside its trust region and
lowers the cost; only otherwise does it damp the step (Levenberg-Marquardt).
On the calibration fits every step is such a step, and the solve itself is
cheap (a few thousand rows, ten parameters), so scipy's set-up and SVD per
iteration were most of the time of a fit: about 40 solves of 3-4 steps each.

:func:`solve` takes those same steps, with scipy's own rules for the trust
radius, the Huber loss and the termination tests (``ftol``, ``xtol``,
``gtol``), so it stops at the same iterate as scipy would, to rounding (the
step is solved from the normal equations, not an SVD). The moment a step
would leave that path (a step outside the trust region, a cost that does not
fall, a non-finite residual, a Jacobian too ill-conditioned for the normal
equations, the evaluation limit), it returns ``None`` and the caller runs
``scipy.optimize.least_squares`` from the start, so the result is scipy's in
every case.
"""
from __future__ import annotations

import math

import numpy as np

EPS = np.finfo(float).eps
#: Smallest eigenvalue ratio of the scaled normal matrix (its condition number is
#: the square of the Jacobian's) for which the normal equations are trusted.
MIN_EIG_RATIO = 1e-13


def _norm(v: np.ndarray) -> float:
    """``np.linalg.norm`` of a vector, as it computes it (``sqrt(v . v)``), without its dispatch."""
    return math.sqrt(v.dot(v))


def _huber(f: np.ndarray, f_scale: float, cost_only: bool = False):
    """scipy's ``huber`` loss of ``f`` with ``f_scale``: ``(rho, rho', rho'')`` or the cost."""
    z = (f / f_scale) ** 2
    inner = z <= 1
    outer = ~inner
    zo = z[outer]
    rho0 = z.copy()
    rho0[outer] = 2 * zo ** 0.5 - 1
    if cost_only:
        return 0.5 * f_scale ** 2 * np.sum(rho0)
    rho1 = np.ones_like(z)
    rho1[outer] = zo ** -0.5
    rho2 = np.zeros_like(z)
    rho2[outer] = -0.5 * zo ** -1.5
    return rho0 * f_scale ** 2, rho1, rho2 / f_scale ** 2


def _robust_scaled(j: np.ndarray, f: np.ndarray, rho):
    """Rows of ``j`` and ``f`` scaled as scipy does for a robust loss."""
    s = rho[1] + 2 * rho[2] * f ** 2
    s[s < EPS] = EPS
    s **= 0.5
    return j * s[:, None], f * (rho[1] / s)


def solve(fun, jac, x0, loss: str = "linear", f_scale: float = 1.0, max_nfev: int | None = None,
          ftol: float = 1e-8, xtol: float = 1e-8, gtol: float = 1e-8):
    """Minimise ``sum(rho(fun(x)))`` along scipy TRF's Gauss-Newton path.

    Parameters
    ----------
    fun : callable
        ``fun(x)`` -> residuals, shape (m,), in units of their noise (dimensionless).
    jac : callable
        ``jac(x)`` -> Jacobian, shape (m, n), at the point ``fun`` was last called with.
    x0 : numpy.ndarray, shape (n,)
        Start values (the parameters' own units).
    loss : {"linear", "huber"}
    f_scale : float
        Soft margin of the Huber loss (dimensionless).
    max_nfev : int, optional
        Evaluation limit (scipy's default ``100 n``).
    ftol, xtol, gtol : float
        scipy's termination tolerances.

    Returns
    -------
    (x, status) or None
        Solution and scipy's termination status (1 gtol, 2 ftol, 3 xtol,
        4 ftol and xtol); ``None`` when scipy would have left the
        Gauss-Newton path, so the caller must run scipy instead.
    """
    if loss not in ("linear", "huber"):
        return None
    x = np.array(x0, float)
    n = x.size
    max_nfev = 100 * n if max_nfev is None else max_nfev
    f = np.asarray(fun(x), float)
    if not np.isfinite(f).all():
        return None
    j = np.asarray(jac(x), float)
    m = f.size
    if m < n:
        return None
    nfev = 1
    robust = loss == "huber"

    def cost_of(r):
        return _huber(r, f_scale, cost_only=True) if robust else 0.5 * np.dot(r, r)

    def scaled(jj, ff):
        return _robust_scaled(jj, ff, _huber(ff, f_scale)) if robust else (jj, ff)

    cost = cost_of(f)
    js, fs = scaled(j, f)
    g = js.T.dot(fs)
    jtj = js.T @ js
    # The column norms of the Jacobian (scipy's x_scale="jac") are the root of J^T J's diagonal.
    scale_inv = np.sqrt(jtj.diagonal())
    scale_inv[scale_inv == 0] = 1
    delta = _norm(x * scale_inv)
    if delta == 0:
        delta = 1.0
    while True:
        if np.abs(g).max() < gtol:
            return x, 1
        if nfev >= max_nfev:
            return None
        d = 1.0 / scale_inv
        a = jtj * (d[:, None] * d)             # (J D)^T (J D)
        g_h = d * g
        w = np.linalg.eigvalsh(a)
        if not (w[0] > MIN_EIG_RATIO * w[-1] > 0):
            return None
        step_h = -np.linalg.solve(a, g_h)
        step_h_norm = _norm(step_h)
        if not step_h_norm <= delta:
            return None          # scipy would solve the trust-region problem here
        step = d * step_h
        jstep = js.dot(step)
        predicted = -(0.5 * np.dot(jstep, jstep) + np.dot(step_h, g_h))
        x_new = x + step
        f_new = np.asarray(fun(x_new), float)
        nfev += 1
        if not np.isfinite(f_new).all():
            return None
        cost_new = cost_of(f_new)
        actual = cost - cost_new
        if actual <= 0:
            return None          # scipy would shrink the radius and damp the step
        if predicted > 0:
            ratio = actual / predicted
        elif predicted == actual == 0:
            ratio = 1.0
        else:
            ratio = 0.0
        if ratio < 0.25:
            delta = 0.25 * step_h_norm
        elif ratio > 0.75 and step_h_norm > 0.95 * delta:
            delta *= 2.0
        step_norm = _norm(step)
        ftol_ok = actual < ftol * cost and ratio > 0.25
        xtol_ok = step_norm < xtol * (xtol + _norm(x))
        x, f, cost = x_new, f_new, cost_new
        if ftol_ok or xtol_ok:
            return x, (4 if ftol_ok and xtol_ok else 2 if ftol_ok else 3)
        j = np.asarray(jac(x), float)
        js, fs = scaled(j, f)
        g = js.T.dot(fs)
        jtj = js.T @ js
        scale_inv = np.maximum(np.sqrt(jtj.diagonal()), scale_inv)
