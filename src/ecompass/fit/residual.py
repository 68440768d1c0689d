"""Statistics of the fit residuals: the relative magnitude spread and the
variance inflation for time-correlated errors."""
from __future__ import annotations

import numpy as np

from .ellipsoid import CHUNK


def residual_pct(m: np.ndarray) -> float:
    """RMS of ``(|m| - mean|m|)`` relative to ``mean|m|``, percent (streamed in chunks)."""
    n = np.concatenate([np.linalg.norm(m[i:i + CHUNK], axis=1) for i in range(0, len(m), CHUNK)])
    return _norm_residual_pct(n)


def _norm_residual_pct(n: np.ndarray) -> float:
    mean = n.mean()
    return float(100.0 * np.sqrt(np.mean((n - mean) ** 2)) / mean)


def _inflation(r: np.ndarray) -> float:
    """Variance inflation for time-correlated residuals (batch means, 30 batches).

    Neighbouring samples of a real recording share their errors, so the
    parameter covariance from independent-sample theory is too small by
    about this factor. It is 1 for independent residuals.
    """
    r = r[np.isfinite(r)]
    if r.size < 300:
        return 1.0
    nb = 30
    size = r.size // nb
    means = r[:size * nb].reshape(nb, size).mean(axis=1)
    v = np.var(r)
    if v <= 0:
        return 1.0
    return float(max(1.0, np.var(means, ddof=1) * size / v))
