"""Which samples a fit uses: the usable rows and the even thinning in time."""
from __future__ import annotations

import numpy as np

#: Samples used by the nonlinear fits (thinned evenly in time beyond this).
MAX_FIT = 4000


def valid_rows(down: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Rows with finite, non-zero gravity and field."""
    ok = np.all(np.isfinite(down), axis=1) & np.all(np.isfinite(mag), axis=1)
    ok &= np.linalg.norm(mag, axis=1) > 0
    ok &= np.linalg.norm(down, axis=1) > 0
    return ok


def thin_rows(n: int, k: int = MAX_FIT) -> np.ndarray:
    """At most ``k`` row indices spread evenly over ``0..n-1`` (time order kept)."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, k).round().astype(int))
