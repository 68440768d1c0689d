"""Robust statistics for the fits: scale estimates, weights, streamed IRLS.

A disturbed sample (a magnet passing, a motor current) has a residual tens
of times the noise, so one of them moves a least-squares fit. These helpers
estimate the noise scale without being moved by such samples, and turn
residuals into weights for iteratively reweighted least squares.
"""
from __future__ import annotations

import numpy as np

from .ellipsoid import CHUNK, design, n_coefficients, quadric_to_calibration, sqrt_spd

#: MAD of a unit normal distribution.
MAD_TO_SIGMA = 1.4826
#: Samples whose residual exceeds this many robust standard deviations are rejected.
REJECT_SIGMA = 4.5


def mad_sigma(r: np.ndarray) -> float:
    """Robust standard deviation: 1.4826 x median absolute deviation from the median.

    Parameters
    ----------
    r : numpy.ndarray
        Residuals, any units; non-finite values are ignored.

    Returns
    -------
    float
        Standard deviation in the units of ``r`` (0 for fewer than 2 values).
    """
    r = np.asarray(r, float).ravel()
    finite = np.isfinite(r)
    if not finite.all():            # (the partitions below copy: r itself is not changed)
        r = r[finite]
    if r.size < 2:
        return 0.0
    d = r - _median_finite(r)
    np.abs(d, out=d)
    return float(MAD_TO_SIGMA * _median_finite(d))


def _median_finite(a: np.ndarray) -> float:
    """``np.median`` of a 1-D array of finite values, by one partition without its checks.

    The same value: the mean of the middle element or of the two middle ones, which
    ``np.median`` sums onto 0.0 (so a middle -0.0 gives +0.0, as there).
    """
    k = a.size // 2
    part = np.partition(a, k)
    if a.size % 2:
        return 0.0 + part[k]
    # The other middle element is the largest of those below: one partition, not two (numpy's
    # selection of two elements at once takes 3 to 7 times as long as its vectorised one of one).
    # Its sign of zero cannot show: 0.0 + -0.0 is +0.0.
    return (0.0 + part[:k].max() + part[k]) / 2


def median(a: np.ndarray) -> float:
    """``np.median`` of a 1-D array, bit for bit (:func:`_median_finite` when every value is finite)."""
    a = np.asarray(a, float)
    if a.ndim == 1 and a.size and np.isfinite(a).all():
        return _median_finite(a)
    return float(np.median(a))


def tukey_weights(u: np.ndarray, c: float = 4.685) -> np.ndarray:
    """Tukey biweight for residuals ``u`` in units of the robust standard deviation."""
    u = np.abs(np.asarray(u, float)) / c
    return np.where(u < 1.0, (1.0 - u * u) ** 2, 0.0)


def robust_algebraic_fit(mag: np.ndarray, model: str = "full", iterations: int = 2):
    """Algebraic quadric fit, reweighted so disturbed samples lose their pull.

    Each pass streams over the samples in chunks, accumulating a weighted
    scatter matrix (memory does not grow with the number of samples). The
    weights are Tukey's biweight of each sample's algebraic residual under
    the previous pass's quadric, in units of its robust standard deviation
    (estimated on a thinned subset).

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss.
    model : {"offset", "diagonal", "full"}
    iterations : int
        Reweighting passes after the first, unweighted one.

    Returns
    -------
    (offset, matrix) or None
        Offset (Gauss) and symmetric ``M`` normalising the fitted surface to
        radius 1 (1/Gauss); ``None`` if the data do not define an ellipsoid
        of that model.
    """
    mag = np.asarray(mag, float)
    centre, scale = conditioning(mag)
    best = _irls(mag, centre, scale, model, iterations)[2]
    if best is None:
        return None
    b, q = best
    return centre + scale * b, sqrt_spd(q) / scale


def conditioning(mag: np.ndarray) -> tuple[np.ndarray, float]:
    """Rough centre (Gauss) and radius (Gauss) that keep the scatter matrix well conditioned."""
    step = max(1, len(mag) // 20000)
    centre = np.median(mag[::step], axis=0)
    scale = float(median(np.linalg.norm(mag[::step] - centre, axis=1))) or 1.0
    return centre, scale


def scatter(mag: np.ndarray, centre: np.ndarray, scale: float, model: str, v=None, sig=None,
            s: np.ndarray | None = None, rows: np.ndarray | None = None) -> np.ndarray:
    """Add the (Tukey-weighted, when ``v`` is given) scatter matrix of ``mag`` to ``s``, in chunks.

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Field, Gauss (any units: the same as ``centre`` and ``scale``).
    centre, scale : numpy.ndarray, float
        Conditioning shift and scale, Gauss.
    model : {"offset", "diagonal", "full"}
    v, sig : numpy.ndarray, float, optional
        The previous quadric and its robust algebraic residual scale (dimensionless).
    s : numpy.ndarray, optional
        Scatter matrix to add to (a new one when not given).
    rows : numpy.ndarray, optional
        ``design((mag - centre) / scale, model)`` when ``mag`` is one chunk and it was made already.
    """
    k = n_coefficients(model)
    s = np.zeros((k, k)) if s is None else s
    for i in range(0, len(mag), CHUNK):
        d = design((mag[i:i + CHUNK] - centre) / scale, model) if rows is None else rows
        if v is not None:
            w = tukey_weights((d @ v) / sig)
            s += (d * w[:, None]).T @ d
        else:
            s += d.T @ d
    return s


def _irls(mag, centre, scale, model, iterations):
    """The reweighted passes of :func:`robust_algebraic_fit`: ``(v, sig, (b, Q) or None)`` in conditioned units."""
    step = max(1, len(mag) // 20000)
    # Where the samples are one chunk and the scale is taken on all of them, every pass and every
    # scale estimate uses the same design rows: they are made once.
    rows = design((mag - centre) / scale, model) if step == 1 and len(mag) <= CHUNK else None
    v = None
    sig = None
    best = None
    for it in range(iterations + 1):
        s = scatter(mag, centre, scale, model, v, sig, rows=rows)
        vals, vecs = np.linalg.eigh(s)
        v = vecs[:, 0]
        out = quadric_to_calibration(v, model)
        if out is None:
            break
        best = out
        ra = (design((mag[::step] - centre) / scale, model) if rows is None else rows) @ v
        sig = mad_sigma(ra - median(ra))
        if sig <= 0:
            break
    return v, sig, best


#: Rows of the ``full`` design that make the ``diagonal`` and ``offset`` designs (``offset``'s first
#: coefficient multiplies ``x^2 + y^2 + z^2``).
_FROM_FULL = {"full": np.eye(10), "diagonal": np.eye(10)[[0, 1, 2, 6, 7, 8, 9]],
              "offset": np.vstack([np.eye(10)[:3].sum(axis=0), np.eye(10)[6:]])}


class AlgebraicStream:
    """The reweighted algebraic fit over a file read in chunks: every sample is seen once.

    The first :attr:`start_rows` rows get the whole reweighted fit of
    :func:`robust_algebraic_fit` (they also fix the conditioning centre and
    scale); each later chunk is added to the ``full`` scatter matrix with
    Tukey weights under the quadric of the chunks before it, so a disturbed
    stretch loses its pull as in the whole-array fit, in one pass. The
    ``diagonal`` and ``offset`` fits are projections of the same matrix.

    Parameters
    ----------
    iterations : int
        Reweighting passes on the first rows.
    start_rows : int
        Rows gathered before the first fit.
    """

    #: A conditioned sample farther than this from the centre (radii) is not a field reading: it
    #: would overflow the fourth powers (the plausibility screen sets such rows aside later).
    FAR = 1e3

    def __init__(self, iterations: int = 2, start_rows: int = 20000):
        self.iterations, self.start_rows = iterations, start_rows
        self.pending, self.held = [], 0
        self.centre = self.scale = self.v = self.sig = None
        self.s = np.zeros((10, 10))
        self.samples = 0

    def add(self, mag: np.ndarray) -> None:
        """Add rows of the raw field (any units, finite rows only)."""
        mag = np.asarray(mag, float)
        if self.centre is None:
            self.pending.append(mag)
            self.held += len(mag)
            if self.held >= self.start_rows:
                self._start()
            return
        for i in range(0, len(mag), CHUNK):          # no chunk-sized temporaries
            m = mag[i:i + CHUNK]
            m = m[np.max(np.abs(m - self.centre), axis=1) < self.FAR * self.scale]
            self.s = scatter(m, self.centre, self.scale, "full", self.v, self.sig, self.s)
            self.samples += len(m)
        if self.sig is not None:
            self.v = np.linalg.eigh(self.s)[1][:, 0]

    def _start(self) -> None:
        mag = np.concatenate(self.pending) if self.pending else np.zeros((0, 3))
        self.pending, self.held = [], 0
        if len(mag) < 10:
            return
        self.centre, self.scale = conditioning(mag)
        mag = mag[np.max(np.abs(mag - self.centre), axis=1) < self.FAR * self.scale]
        v, sig, best = _irls(mag, self.centre, self.scale, "full", self.iterations)
        if best is not None and sig is not None and sig > 0:
            self.v, self.sig = v, sig
        self.s = scatter(mag, self.centre, self.scale, "full", self.v, self.sig)
        self.samples = len(mag)

    def result(self, model: str = "full"):
        """``(offset, M)`` of ``model`` in the units of the rows added, as :func:`robust_algebraic_fit`; or None."""
        if self.centre is None:
            self._start()
        if self.centre is None:
            return None
        t = _FROM_FULL[model]
        v = np.linalg.eigh(t @ self.s @ t.T)[1][:, 0]
        out = quadric_to_calibration(v, model)
        if out is None:
            return None
        b, q = out
        return self.centre + self.scale * b, sqrt_spd(q) / self.scale
