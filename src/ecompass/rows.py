"""Per-row sizes of (N, 3) arrays of vectors (the norm and the largest component), and row selection.

The heading path takes them many times per row (units, mixed-unit and
tilt checks, the quasi-static share, the disturbance test). The compiled
kernels (:mod:`ecompass.compiled`) give the very numbers of the numpy
expressions they stand for, in one pass without temporaries; without them
the numpy expressions run.
"""
from __future__ import annotations

import numpy as np


def _rows(v) -> np.ndarray | None:
    """``v`` as float64 rows of 3 contiguous values (a copy only when needed), or None for another shape."""
    a = np.asarray(v, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        return None
    if a.strides[1] != 8 or a.strides[0] % 8:
        a = np.ascontiguousarray(a)
    return a


def _kernel(name: str, v) -> np.ndarray | None:
    from . import compiled

    lib = compiled.columns()
    a = None if lib is None else _rows(v)
    if a is None:
        return None
    out = np.empty(len(a))
    if len(a):
        getattr(lib, name)(len(a), compiled.address(a), a.strides[0] // 8, compiled.address(out))
    return out


def row_norm(v) -> np.ndarray:
    """Euclidean norm of each row: exactly ``np.linalg.norm(v, axis=1)``.

    Parameters
    ----------
    v : array_like, shape (N, 3)
        Vectors, any unit (the norm has the same unit).

    Returns
    -------
    numpy.ndarray, shape (N,)
    """
    out = _kernel("ecompass_row_norms", v)
    return np.linalg.norm(np.asarray(v, float), axis=1) if out is None else out


def finite_norms(v, nonzero: bool = False) -> np.ndarray:
    """The finite row norms of ``v`` (:func:`row_norm`), and only the positive ones when ``nonzero``.

    Parameters
    ----------
    v : array_like, shape (N, 3)
        Vectors, any unit.
    nonzero : bool
        Drop all-zero rows too (a magnetometer's missing reading).
    """
    n = row_norm(v)
    return n[(np.isfinite(n) & (n > 0)) if nonzero else np.isfinite(n)]


def row_max_abs(v) -> np.ndarray:
    """Largest absolute component of each row, NaN skipped, 0 for a row of NaN.

    Exactly ``np.nanmax(np.abs(v), axis=1, initial=0.0)``.

    Parameters
    ----------
    v : array_like, shape (N, 3)
        Vectors, any unit (the result has the same unit).

    Returns
    -------
    numpy.ndarray, shape (N,)
    """
    out = _kernel("ecompass_row_max_abs", v)
    if out is None:
        with np.errstate(invalid="ignore"):
            out = np.nanmax(np.abs(np.asarray(v, float)), axis=1, initial=0.0)
    return out


def row_finite(v) -> np.ndarray:
    """Whether every component of each row is finite: exactly ``np.all(np.isfinite(v), axis=1)``.

    Parameters
    ----------
    v : array_like, shape (N, K)
        Rows of values, any unit.

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
    """
    f = np.isfinite(np.asarray(v))
    if f.ndim != 2 or f.shape[1] == 0:
        return np.all(f, axis=1)
    # Column by column: numpy's reduction over a short last axis costs ~8x more.
    out = f[:, 0].copy()
    for j in range(1, f.shape[1]):
        out &= f[:, j]
    return out


def take_rows(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``a[rows]`` for the rows of an (N, k) array (``rows`` indices or a boolean mask): the same copy.

    By ``take``: numpy's fancy indexing of an (N, 3) array copies row by row through its
    general indexing machinery, about ten times slower (60 against 6 us for 4000 rows).
    """
    rows = np.asarray(rows)
    if rows.dtype == bool:
        rows = np.flatnonzero(rows)
    return np.asarray(a).take(rows, axis=0)


class RowSizes:
    """The row norms of one (N, 3) array and the medians of its finite (and non-zero) ones, each taken once.

    Several checks take the median magnitude of one sensor's rows: the units detection, the mixed-units
    check, the heading's units check and the disturbance test's reference field. One object per array
    gives each of them what :func:`finite_norms` and :func:`ecompass.median.median` give, from one norm
    pass; where the array has no all-zero row its finite and its finite non-zero norms are the same
    values, so one median serves both.

    Parameters
    ----------
    array : numpy.ndarray, shape (N, 3)
        The vectors, any unit; the object belongs to this very array (see :meth:`of`).
    norms : numpy.ndarray, shape (N,), optional
        ``row_norm(array)`` when the caller has it (the rows of another array with the same norms).
    """

    def __init__(self, array, norms: np.ndarray | None = None):
        self.array = array
        self.norms = row_norm(array) if norms is None else norms
        self._finite = None       # finite_norms(array), finite_norms(array, nonzero=True)
        self._median = {}

    @staticmethod
    def of(v, known: "RowSizes | None") -> "RowSizes":
        """``known`` when it belongs to the array ``v`` itself, else the sizes of ``v``."""
        return known if known is not None and known.array is v else RowSizes(v)

    def same_norms(self, array) -> "RowSizes":
        """These sizes for another array whose rows have exactly these norms (``-array``, for one)."""
        out = RowSizes(array, self.norms)
        out._finite, out._median = self._finite, self._median
        return out

    def finite(self, nonzero: bool = False) -> np.ndarray:
        """Exactly ``finite_norms(array, nonzero)`` (do not change it: it is shared)."""
        if self._finite is None:
            n = self.norms
            fin = np.isfinite(n)
            every = n[fin]
            pos = fin & (n > 0)
            # No finite zero norm: the non-zero ones are the same values.
            self._finite = (every, every if np.count_nonzero(pos) == every.size else n[pos])
        return self._finite[bool(nonzero)]

    def median(self, nonzero: bool = False) -> float:
        """``median(finite_norms(array, nonzero))``, from the same values (NaN when there are none)."""
        sel = self.finite(nonzero)
        key = 0 if sel is self._finite[0] else 1      # one key for both when they are one array
        if key not in self._median:
            from .median import median

            self._median[key] = median(sel) if sel.size else float("nan")
        return self._median[key]
