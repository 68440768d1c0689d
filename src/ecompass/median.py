"""The median of a 1-D float array: ``np.median``'s value, without importing ``numpy.ma``.

``np.median`` imports ``numpy.ma`` on its first call (about 20 ms of a
command's start-up: ``ecompass inspect`` on a small file) and copies its input
before partitioning it. This is the same computation, step by step: a
partition at the middle element(s) and at the last place (where NaN sorts),
the mean of the middle one or two (as ``np.mean`` sums them), and NaN when the array holds a NaN. So the
result is the same float, bit for bit. ``overwrite=True`` partitions the
caller's temporary in place instead of a copy.
"""
from __future__ import annotations

import numpy as np


def median(x: np.ndarray, overwrite: bool = False) -> float:
    """Median of the values of ``x`` (any units): ``float(np.median(x))`` exactly.

    Parameters
    ----------
    x : numpy.ndarray, shape (N,)
        Values (float64; other inputs go to ``np.median`` itself).
    overwrite : bool
        Partition ``x`` in place (its order changes); for a temporary the caller owns.

    Returns
    -------
    float
        NaN when ``x`` holds a NaN (as ``np.median``); ``np.median``'s own
        result (NaN and a warning) when ``x`` is empty.
    """
    a = np.asarray(x)
    if a.ndim != 1 or a.dtype != np.float64 or a.size == 0:
        return float(np.median(a))
    n = a.size
    half = n // 2
    # The kth list np.median uses, in its order (-1 puts a NaN, if any, last).
    kth = [half - 1, half, -1] if n % 2 == 0 else [half, -1]
    if overwrite and a.flags.writeable:
        a.partition(kth)
        part = a
    else:
        part = np.partition(a, kth)
    if np.isnan(part[-1]):
        return float("nan")
    # np.mean of the middle one or two: a sum that starts from 0.0 (so -0.0 gives 0.0), over the count.
    if n % 2:
        return float((0.0 + part[half]) / 1.0)
    return float(((0.0 + part[half - 1]) + part[half]) / 2.0)
