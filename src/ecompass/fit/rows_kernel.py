"""The geometric fit's residuals and Jacobian from the compiled kernel (``c/host/fit_rows.c``).

:mod:`ecompass.fit.geometric` builds both from about forty numpy passes
over the few thousand thinned samples of a fit; the kernel goes through the
samples in cache-sized blocks, with loops the compiler vectorises (the
``asin`` of the dip residual stays with numpy's vectorised ``arcsin``), and
writes the Jacobian column by column. It sums each 3-term dot product left
to right, where BLAS and ``einsum`` may sum in another order, so the two
paths agree to rounding (about 1e-15 relative), not bit for bit; the
solver's tolerances are 1e-8.
Without the compiled kernels (no C compiler, ``ECOMPASS_NO_COMPILED=1``, or
a build of older sources) :func:`available` is False and the numpy code runs.
"""
from __future__ import annotations

import numpy as np

from .. import compiled

#: Most parameters the compiled Jacobian takes (``ECOMPASS_FIT_MAX_PARAMS``).
MAX_PARAMS = 32


def available() -> bool:
    """Whether the compiled fit kernels are loaded."""
    return compiled.kernel("ecompass_fit_jacobian") is not None


def _rows3(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 3)


class Rows:
    """The samples of one fit as contiguous float64 rows, ready for the kernels.

    Parameters
    ----------
    mag1 : numpy.ndarray, shape (N1, 3)
        Raw field of the magnitude-residual rows, Gauss.
    mag2, down2 : numpy.ndarray, shape (N2, 3)
        Raw field (Gauss) and unit gravity of the dip-residual rows.
    """

    def __init__(self, mag1, mag2, down2):
        self.mag1, self.mag2, self.down2 = _rows3(mag1), _rows3(mag2), _rows3(down2)
        self._a = (compiled.address(self.mag1), len(self.mag2), compiled.address(self.mag2),
                   compiled.address(self.down2))
        # Looked up once: a fit calls these some hundred times on the same rows.
        self._residuals = compiled.kernel("ecompass_fit_residuals")
        self._jacobian = compiled.kernel("ecompass_fit_jacobian")
        self._coef = np.empty(16)
        self._coef_at = compiled.address(self._coef)

    def residuals(self, b, m, delta: float, g: float, s1: float = 1.0) -> np.ndarray:
        """``r1 / s1`` (N1 rows) then the unscaled ``r2`` (N2 rows, radians).

        ``b`` offset (Gauss), ``m`` matrix (1/Gauss), ``delta`` dip (radians), ``g`` the gain
        ``|det M|^(1/3)`` (1/Gauss), ``s1`` the divisor of ``r1`` (Gauss; 1: unscaled).
        """
        _coef(b, m, delta, g, s1, 1.0, self._coef)
        n1 = len(self.mag1)
        r = np.empty(n1 + len(self.mag2))
        at = compiled.address(r)
        self._residuals(n1, *self._a, self._coef_at, at, at + 8 * n1)
        tail = r[n1:]
        np.arcsin(tail, out=tail)
        tail -= delta
        return r

    def jacobian(self, b, m, delta: float, g: float, s1: float, w: float, r2, jb, jm, dg, dw) -> np.ndarray:
        """Jacobian of ``r1 / s1`` and ``r2 / w``, shape (N1 + N2, P) (Fortran order), the last parameter ``delta``.

        ``w`` the divisor of ``r2`` (radians); ``r2`` the unscaled dip residuals (radians, N2); ``jb`` = db/dp (3, P), ``jm`` = dM/dp
        (9, P, row-major entries of ``M``), ``dg`` = dg/dp and ``dw`` = dw/dp (P,).
        """
        _coef(b, m, delta, g, s1, w, self._coef)
        npar = len(dg)
        d = np.concatenate([np.ravel(jm), np.ravel(jb), dg, dw]).astype(np.float64, copy=False)
        r2 = np.ascontiguousarray(r2, dtype=np.float64)
        n1 = len(self.mag1)
        cols = np.empty((npar, n1 + len(self.mag2)))       # the kernel writes column by column
        status = self._jacobian(n1, *self._a, self._coef_at, npar, compiled.address(d), compiled.address(r2),
                                compiled.address(cols))
        if status != 0:
            raise ValueError(f"ecompass_fit_jacobian: {npar} parameters, at most {MAX_PARAMS}")
        return cols.T


def _coef(b, m, delta, g, s1, w, coef) -> np.ndarray:
    """The kernels' 16 coefficients into ``coef``: ``b``, ``M`` row by row, ``delta``, ``g``, ``s1``, ``w``."""
    coef[:3] = b
    coef[3:12] = np.ravel(m)
    coef[12:] = (delta, g, s1, w)
    return coef
