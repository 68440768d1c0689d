"""The median and percentiles of a 1-D float array: ``np.median``'s and ``np.percentile``'s values, without
importing ``numpy.ma``.

``np.median`` imports ``numpy.ma`` on its first call (about 20 ms of a
command's start-up: ``ecompass inspect`` on a small file) and copies its input
before partitioning it. This is the same value: the middle order statistic(s)
(one partition at the middle, the lower middle as the largest value below it),
their mean as ``np.mean`` sums them, and NaN when the array holds a NaN. So the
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
        Partition ``x`` in place (its order changes, and numpy's vectorised selection may swap the
        signs of equal zeros); for a temporary the caller owns.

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
    # One selection, at the middle: numpy's selection of several elements at once (np.median asks for
    # the middle one or two and the last) takes about 5x as long on 10^6 values. The values are the
    # same order statistics: what np.median's partition puts there, this one puts there too.
    if overwrite and a.flags.writeable:
        a.partition(half)
        part = a
    else:
        part = np.partition(a, half)
    # NaN sorts after every number, so any NaN lies at or after the middle, and max propagates it.
    if np.isnan(part[half:].max()):
        return float("nan")
    # np.mean of the middle one or two: a sum that starts from 0.0 (so -0.0 gives 0.0), over the count.
    # The lower middle is the largest value below the middle; its sign of zero cannot show (0.0 + -0.0).
    if n % 2:
        return float((0.0 + part[half]) / 1.0)
    return float(((0.0 + part[:half].max()) + part[half]) / 2.0)


def percentile(x: np.ndarray, q):
    """Percentile(s) of the values of ``x`` (any units): ``np.percentile(x, q)`` exactly (linear method).

    ``np.percentile`` imports ``numpy.ma`` on its first call (through ``np.unique``); this takes the
    same steps: indices ``(n - 1) q / 100``, their neighbours, a partition, and numpy's
    interpolation ``a + (b - a) g`` (``b - (b - a)(1 - g)`` from ``g = 0.5`` on), NaN when ``x``
    holds one.

    Parameters
    ----------
    x : numpy.ndarray, shape (N,)
        Values (float64; other inputs go to ``np.percentile`` itself).
    q : float or sequence of float
        Percentiles, 0 to 100.

    Returns
    -------
    numpy.float64 or numpy.ndarray
        As ``np.percentile``: a scalar for a scalar ``q``, else an array of ``len(q)``.
    """
    a = np.asarray(x)
    qs = np.true_divide(q, 100)
    if a.ndim != 1 or a.dtype != np.float64 or a.size == 0 or qs.ndim > 1 or qs.dtype != np.float64 \
            or not np.all((qs >= 0) & (qs <= 1)):
        return np.percentile(a, q)
    n = a.size
    virtual = np.atleast_1d((n - 1) * qs)
    prev = np.floor(virtual)
    nxt = prev + 1
    above, below = virtual >= n - 1, virtual < 0
    prev[above] = nxt[above] = -1
    prev[below] = nxt[below] = 0
    prev, nxt = prev.astype(np.intp), nxt.astype(np.intp)
    part = np.partition(a, np.concatenate(([0, -1], prev, nxt)))     # repeats are allowed: no np.unique
    gamma = virtual - prev
    lo, hi = part[prev], part[nxt]
    diff = hi - lo
    out = lo + diff * gamma
    np.subtract(hi, diff * (1 - gamma), out=out, where=gamma >= 0.5)
    if np.isnan(part[-1]):
        out[:] = part[-1]
    return out if qs.ndim else out[0]
