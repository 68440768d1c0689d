"""Geometric refinement with scipy's least squares: field magnitude and dip angle.

Two residuals are minimised together, each in units of its own noise:

``r1 = (|M (m - b)| - 1) / g``, ``g = det(M)^(1/3)``
    the calibrated field has constant magnitude (``M`` is normalised so the
    field is 1); every sample. Dividing by the gain ``g`` puts the residual
    in raw units (Gauss), so its noise does not depend on the parameters: a
    fit of ``|M (m - b)| - 1`` alone could lower the noise term by lowering
    the gain where the data do not pin it (the vertical of level data).
``r2 = asin(d . M (m - b) / |M (m - b)|) - delta``
    the angle between gravity ``d`` and the field is constant (``delta`` is
    the dip angle, radians); quasi-static samples only. The residual is an
    angle, not its sine, because the angle's noise does not depend on the
    dip: with the sine, a fit could lower the accelerometer-noise term
    ``sigma_a cos(delta)`` by steepening the dip, which biases the z offset
    of level data.

The second residual is what makes partial coverage (tilts within +/-30 deg)
well determined, and it is the only one that can see a rotation between the
magnetometer and accelerometer axes (``M = R S``), because a rotation leaves
``|M (m - b)|`` unchanged.

Parameter layouts (``delta`` always last)::

    none      k                  M = k I, b = 0 (the raw readings as they are)
    offset    b(3), k            M = k I
    diagonal  b(3), d(3)         M = diag(d)
    full      b(3), s(6)         M = symmetric(s)
    2d        b'(2 or 3), s(3)   M = U^T blockdiag(S2, sqrt(det S2)) U, b = U^T b'
    align     + w(3)             M <- Rotation(w) M     (3-D models only)

For ``2d``, ``U`` rotates body axes into the mean level frame, ``S2`` is the
horizontal soft iron and the vertical gain is the horizontal geometric mean
(level turns cannot measure it); the level-frame z offset ``b'_z`` is either
estimated or held at a given value.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..rows import take_rows
from . import gauss_newton, rows_kernel
from .robust import REJECT_SIGMA, mad_sigma, median

_IU = np.triu_indices(3)
#: Smallest noise scales used to normalise residuals (dimensionless), so a
#: noise-free synthetic set does not divide by zero.
_MIN_SIGMA = 1e-5
#: Clip of the sine of the dip inside asin (keeps its derivative finite).
_XMAX = 1.0 - 1e-9


def gain(m: np.ndarray) -> float:
    """Geometric-mean gain of ``M``: ``|det M|^(1/3)`` (1/Gauss for a normalised ``M``)."""
    return float(np.cbrt(abs(np.linalg.det(m))))


def _dip(mu: float) -> float:
    return float(np.arcsin(np.clip(mu, -_XMAX, _XMAX)))


@dataclass
class Spec:
    """What is being fitted.

    Attributes
    ----------
    model : {"none", "offset", "diagonal", "full", "2d"}
    align : bool
        Fit a magnetometer-to-accelerometer rotation (3-D models).
    level : numpy.ndarray, shape (3, 3), optional
        ``2d``: rotation from body axes to the mean level frame.
    bz : float, optional
        ``2d``: level-frame z offset held fixed (Gauss); ``None`` = estimated.
    soft2d : bool
        ``2d``: fit the horizontal soft iron (ellipse) or only a gain (circle).
    """

    model: str
    align: bool = False
    level: np.ndarray | None = None
    bz: float | None = None
    soft2d: bool = True

    @property
    def n_params(self) -> int:
        """Number of calibration parameters (excluding ``mu``)."""
        k = {"none": 1, "offset": 4, "diagonal": 6, "full": 9}.get(self.model)
        if k is None:
            k = 2 + (1 if self.bz is None else 0) + (3 if self.soft2d else 1)
        return k + (3 if self.align else 0)

    def name(self) -> str:
        return self.model + ("+align" if self.align else "")


def _sym(s):
    m = np.zeros((3, 3))
    m[_IU] = s
    return m + m.T - np.diag(np.diag(m))


def unpack(p: np.ndarray, spec: Spec):
    """Parameter vector -> ``(b, M, mu)``: ``b`` in Gauss, ``M`` in 1/Gauss, ``mu`` sine of the dip."""
    p = np.asarray(p, float)
    mu = np.sin(p[-1])
    if spec.model == "2d":
        u = spec.level
        i = 2
        bl = np.array([p[0], p[1], spec.bz if spec.bz is not None else p[2]])
        if spec.bz is None:
            i = 3
        if spec.soft2d:
            s2 = np.array([[p[i], p[i + 1]], [p[i + 1], p[i + 2]]])
        else:
            s2 = np.eye(2) * p[i]
        ml = np.zeros((3, 3))
        ml[:2, :2] = s2
        ml[2, 2] = np.sqrt(abs(np.linalg.det(s2)))
        return u.T @ bl, u.T @ ml @ u, mu
    if spec.model == "none":
        b = np.zeros(3)
        m = np.eye(3) * p[0]
        j = 1
    elif spec.model == "offset":
        b = p[:3]
        m = np.eye(3) * p[3]
        j = 4
    elif spec.model == "diagonal":
        b = p[:3]
        m = np.diag(p[3:6])
        j = 6
    else:
        b = p[:3]
        m = _sym(p[3:9])
        j = 9
    if spec.align:
        m = _rodrigues(p[None, j:j + 3])[0] @ m
    return b, m, mu


def pack(b: np.ndarray, m: np.ndarray, mu: float, spec: Spec) -> np.ndarray:
    """Start values for ``spec`` from a symmetric (or near-symmetric) ``M`` and ``b``.

    The rotation, where fitted, starts at zero; ``M`` is projected onto the
    model's form (its diagonal, its mean gain, its level-frame block).
    """
    b = np.asarray(b, float)
    m = np.asarray(m, float)
    m = 0.5 * (m + m.T)
    if spec.model == "2d":
        u = spec.level
        bl = u @ b
        ml = u @ m @ u.T
        s2 = ml[:2, :2]
        head = [bl[0], bl[1]] + ([bl[2]] if spec.bz is None else [])
        if spec.soft2d:
            soft = [s2[0, 0], s2[0, 1], s2[1, 1]]
        else:
            soft = [np.sqrt(abs(np.linalg.det(s2)))]
        return np.array(head + soft + [_dip(mu)], float)
    if spec.model in ("none", "offset"):
        core = [np.cbrt(abs(np.linalg.det(m)))]
    elif spec.model == "diagonal":
        core = list(np.diag(m))
    else:
        core = list(m[_IU])
    rot = [0.0, 0.0, 0.0] if spec.align else []
    head = [] if spec.model == "none" else list(b)
    return np.array(head + core + rot + [_dip(mu)], float)


@dataclass
class Priors:
    """Known facts about the site.

    Attributes
    ----------
    inclination_deg : float, optional
        Inclination, degrees, positive down.
    inclination_sigma_deg : float
        Its uncertainty, degrees (the World Magnetic Model is good to a
        fraction of a degree away from local anomalies).
    field_g : float, optional
        Field strength, Gauss.
    field_sigma : float
        Its relative uncertainty.
    use_field_for_gain : bool
        Take the field as a constraint on the sensor's gain (2-D only: with
        the raw readings in correct Gauss it fixes the vertical offset).
    use_inclination : bool
        Use the inclination as a residual (otherwise it is only reported).
    z_offset_g, z_sigma_g : float
        ``2d`` with a free z offset: a weak prior on the level-frame z offset
        (Gauss) that keeps the fit from wandering where level turns leave
        it undetermined; wide enough not to move it where the tilts do
        determine it.
    """

    inclination_deg: float | None = None
    inclination_sigma_deg: float = 0.5
    field_g: float | None = None
    field_sigma: float = 0.02
    use_field_for_gain: bool = False
    use_inclination: bool = True
    z_offset_g: float | None = None
    z_sigma_g: float = 0.3


def _prior_rows(p, spec: Spec, priors: Priors | None):
    """Residual rows for the priors (already in units of their uncertainty)."""
    if priors is None:
        return np.zeros(0)
    rows = []
    if priors.inclination_deg is not None and priors.use_inclination:
        rows.append((p[-1] - np.radians(priors.inclination_deg)) / np.radians(priors.inclination_sigma_deg))
    if priors.z_offset_g is not None and spec.model == "2d" and spec.bz is None:
        rows.append((p[2] - priors.z_offset_g) / priors.z_sigma_g)
    if priors.field_g and priors.use_field_for_gain:
        _, m, _ = unpack(p, spec)
        gain = np.cbrt(abs(np.linalg.det(m)))      # 1 / field in raw units
        rows.append((1.0 / gain - priors.field_g) / (priors.field_sigma * priors.field_g))
    return np.asarray(rows, float)


@dataclass
class Problem:
    """Samples of one fit: raw field, unit gravity and which rows enter ``r2``."""

    mag: np.ndarray
    down: np.ndarray
    use_dip: np.ndarray
    # The arrays are not changed after construction, so what is gathered from them is kept:
    # the kernel's rows (:func:`residual_parts`) and the held-out folds (:func:`ecompass.fit.select.held_out`).
    cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def subset(self, rows: np.ndarray) -> "Problem":
        return Problem(take_rows(self.mag, rows), take_rows(self.down, rows), self.use_dip[rows])

    def kernel_rows(self):
        """``(rows_kernel.Rows of every row and the dip rows, the dip rows or None when all are)``."""
        hit = self.cache.get("kernel")
        if hit is None:
            dip = np.asarray(self.use_dip, bool)
            if dip.all():
                hit = (rows_kernel.Rows(self.mag, self.mag, self.down), None)
            else:
                rows = np.flatnonzero(dip)
                hit = (rows_kernel.Rows(self.mag, take_rows(self.mag, rows), take_rows(self.down, rows)), rows)
            self.cache["kernel"] = hit
        return hit


def residual_parts(p, spec: Spec, prob: Problem):
    """Unscaled ``r1`` (all rows) and ``r2`` (rows with ``use_dip``, NaN elsewhere)."""
    b, m, mu = unpack(p, spec)
    if rows_kernel.available():
        n = len(prob.mag)
        kr, rows = prob.kernel_rows()
        r = kr.residuals(b, m, p[-1], gain(m))
        if rows is None:
            return r[:n], r[n:]
        r2 = np.full(n, np.nan)
        r2[rows] = r[n:]
        return r[:n], r2
    c = (prob.mag - b) @ m.T
    n = np.sqrt(np.einsum("ij,ij->i", c, c))
    r1 = (n - 1.0) / gain(m)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = np.clip(np.einsum("ij,ij->i", prob.down, c) / n, -_XMAX, _XMAX)
        r2 = np.arcsin(x) - p[-1]
    r2 = np.where(prob.use_dip, r2, np.nan)
    return r1, r2


def _param_derivatives(p, spec: Spec):
    """``db/dp`` (3, P), ``dM/dp`` (9, P) and ``dmu/dp`` (P,) by central differences.

    These are tiny functions of the parameters only, so differencing them is
    cheap and exact enough; the per-sample part of the Jacobian is analytic.
    """
    if spec.model in _LINEAR and spec.align:
        return _aligned_derivatives(p, spec)

    def bm(q):
        b, m, _ = unpack(q, spec)
        return np.concatenate([b, m.ravel()])

    j = central_difference(bm, p, 1e-7)
    jmu = np.zeros(len(p))
    jmu[-1] = 1.0
    return j[:3], j[3:], jmu


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (K, 3, 3) of rotation vectors ``w`` (K, 3), radians."""
    th = np.linalg.norm(w, axis=1)
    k = np.zeros((len(w), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th ** 2 / 6.0, np.sin(ths) / ths)
    c = np.where(small, 0.5 - th ** 2 / 24.0, (1.0 - np.cos(ths)) / ths ** 2)
    return np.eye(3) + a[:, None, None] * k + c[:, None, None] * (k @ k)


def _aligned_derivatives(p, spec: Spec):
    """As :func:`_param_derivatives` for ``M = R(w) S`` with a linear ``S``: the ``S`` part exact,
    the rotation part by central differences of the rotation alone (one batched evaluation)."""
    base = Spec(spec.model)
    jb0, js0, jmu0 = _linear_derivatives(base)
    j = spec.n_params - 3                 # first rotation parameter
    w = np.asarray(p, float)[j:j + 3]
    _, sm, _ = unpack(np.concatenate([p[:j], p[-1:]]), base)
    r = _rodrigues(w[None, :])[0]
    h = 1e-7 * np.maximum(1.0, np.abs(w))
    steps = np.concatenate([w + np.diag(h), w - np.diag(h)])
    rr = _rodrigues(steps)
    dr = (rr[:3] - rr[3:]) / (2 * h)[:, None, None]           # dR/dw_k
    n = len(p)
    jb = np.zeros((3, n))
    jb[:, :j] = jb0[:, :j]
    jm = np.zeros((9, n))
    # d(R S)/ds = R dS/ds; d(R S)/dw_k = dR/dw_k S
    ds = js0[:, :j].reshape(3, 3, j)
    jm[:, :j] = np.einsum("ab,bcj->acj", r, ds).reshape(9, j)
    jm[:, j:j + 3] = np.einsum("kab,bc->ack", dr, sm).reshape(9, 3)
    jmu = np.zeros(n)
    jmu[-1] = 1.0
    return jb, jm, jmu


def central_difference(f, p, rel_step: float, diff=None) -> np.ndarray:
    """``d f / d p_j`` by central differences, one column per parameter.

    The last parameter (the dip cosine ``mu``) does not enter the
    calibration, so its column is left at 0. Steps are ``rel_step`` times
    ``max(1, |p_j|)``; ``diff(a, b)`` replaces ``a - b`` (for angles that wrap).
    """
    p = np.asarray(p, float)
    out = None
    for j in range(len(p) - 1):
        h = rel_step * max(1.0, abs(p[j]))
        pp = p.copy()
        pm = p.copy()
        pp[j] += h
        pm[j] -= h
        d = f(pp) - f(pm) if diff is None else diff(f(pp), f(pm))
        if out is None:
            out = np.zeros(np.shape(d) + (len(p),))
        out[..., j] = d / (2 * h)
    return out


def jacobian_parts(p, spec: Spec, prob: Problem):
    """Jacobians of unscaled ``r1`` and ``r2`` with respect to ``p``."""
    derivs = _param_derivatives(p, spec)
    return (_jacobian_rows(p, spec, prob.mag, prob.down, 1, derivs),
            _jacobian_rows(p, spec, prob.mag, prob.down, 2, derivs))


def _jacobian_rows(p, spec: Spec, mag, down, part: int, derivs):
    """Jacobian of unscaled ``r1`` (``part=1``) or ``r2`` (``part=2``) on the given rows.

    ``derivs`` is :func:`_param_derivatives` at ``p``, computed once per Jacobian.
    """
    b, m, mu = unpack(p, spec)
    jb, jm, jmu = derivs
    x = mag - b
    c = x @ m.T
    n = np.sqrt(np.einsum("ij,ij->i", c, c))
    n = np.where(n > 0, n, 1.0)
    u = c / n[:, None]

    def chain(g):
        dm = (g[:, :, None] * x[:, None, :]).reshape(len(x), 9)
        return dm @ jm - (g @ m) @ jb

    if part == 1:
        g = gain(m)
        dg = (g / 3.0) * (np.linalg.inv(m).T.ravel() @ jm)      # d det^(1/3) = g/3 tr(M^-1 dM)
        return chain(u) / g - ((n - 1.0) / g ** 2)[:, None] * dg[None, :]
    dd = np.clip(np.einsum("ij,ij->i", down, u), -_XMAX, _XMAX)
    g2 = (down - dd[:, None] * u) / (n * np.sqrt(1.0 - dd * dd))[:, None]
    return chain(g2) - jmu[None, :]


def covariance_from_normal(jtj: np.ndarray) -> np.ndarray:
    """Inverse of ``J^T J``; directions the data do not determine get a huge variance.

    A plain pseudo-inverse would give such directions *zero* variance and make
    an undetermined parameter look exact.
    """
    jtj = 0.5 * (jtj + jtj.T)
    w, v = np.linalg.eigh(jtj)
    top = max(float(w.max()), 1e-300) if w.size else 1.0
    w = np.where(w > top * 1e-13, w, top * 1e-13 if top > 0 else 1e-300)
    return (v / w) @ v.T


@dataclass
class GeometricFit:
    """Result of :func:`refine`.

    Attributes
    ----------
    p : numpy.ndarray
        Parameters (layout in the module docstring).
    spec : Spec
    sigma1, sigma2 : float
        Noise of ``r1`` (Gauss) and ``r2`` (radians), RMS over the inliers.
    inlier1, inlier2 : numpy.ndarray of bool
        Rows kept for ``r1`` and ``r2``.
    cov : numpy.ndarray
        Parameter covariance (from the Jacobian at the solution, inliers).
    rss : float
        Sum of squared scaled inlier residuals.
    refits : dict
        Parameters of the held-out refits, by fold (see
        :func:`ecompass.fit.select.held_out`), kept so that a model compared
        twice is refitted once.
    sensitivity : dict
        Heading sensitivities to the parameters, by parameters and tilt, kept for
        :func:`ecompass.fit.select.heading_uncertainty`.
    """

    p: np.ndarray
    spec: Spec
    sigma1: float
    sigma2: float
    inlier1: np.ndarray
    inlier2: np.ndarray
    cov: np.ndarray
    rss: float
    success: bool = True
    extra: dict = field(default_factory=dict)
    sigma_accel: float = 0.0
    # Not an __init__ argument: a copy (dataclasses.replace, say with other inliers) starts with
    # no refits of its own rather than sharing these; a caller may hand it a copy of the dict
    # (each entry names the problem, priors and inlier rows it was solved for, and is used
    # only for the same ones).
    refits: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    sensitivity: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def calibration(self):
        """``(offset, M, mu)`` with ``|M (m - b)| ~ 1``."""
        return unpack(self.p, self.spec)


def dip_scale(m: np.ndarray, s1: float, sa: float) -> float:
    """Noise of ``r2`` (radians): accelerometer part ``sa`` and field part ``s1 * gain``.

    Field noise of ``s1`` Gauss turns the field direction by ``s1 * g``
    radians; keeping this dependence on the gain in the weights takes away a
    fit's incentive to lower the gain to make the dip residual look quieter.
    """
    return float(np.sqrt(sa * sa + (s1 * gain(m)) ** 2))


def scaled(p, spec: Spec, prob: Problem, s1: float, sa: float, rows1, rows2, want_jac: bool = False):
    """``r1/s1`` on ``rows1``, ``r2/w`` on ``rows2`` (and their Jacobian)."""
    return _scaled_rows(p, spec, _Rows(prob, rows1, rows2), s1, sa, want_jac)


class _Rows:
    """The rows of the two residuals, gathered once per solve, and the last evaluation's state.

    The solver asks for the Jacobian at the point it has just evaluated, so
    the calibrated field of that evaluation is kept and reused.
    """

    def __init__(self, prob: Problem | None, rows1, rows2, gathered=None):
        if gathered is None:
            self.mag1, self.mag2 = take_rows(prob.mag, rows1), take_rows(prob.mag, rows2)
            self.down2 = take_rows(prob.down, rows2)
        else:
            self.mag1, self.mag2, self.down2 = gathered
        self.last = None          # (parameters, what the last evaluation computed)
        self.kernel = rows_kernel.Rows(self.mag1, self.mag2, self.down2) if rows_kernel.available() else None

    def evaluate(self, p, spec: Spec) -> "_Eval":
        key = np.asarray(p, float).tobytes()
        if self.last is None or self.last[0] != key:
            self.last = (key, _Eval(p, spec, self))
        return self.last[1]

    def residuals(self, p, spec: Spec):
        """``r1`` and ``r2`` at ``p``."""
        e = self.evaluate(p, spec)
        return e.r1, e.r2


class _Eval:
    """``r1`` and ``r2`` at one parameter vector, with what their Jacobian needs."""

    def __init__(self, p, spec: Spec, rows: _Rows):
        self.p = np.asarray(p, float)
        self.b, self.m, _ = unpack(p, spec)
        self.g = gain(self.m)
        self.x1 = rows.mag1 - self.b
        self.c1 = self.x1 @ self.m.T
        self.n1 = np.sqrt(np.einsum("ij,ij->i", self.c1, self.c1))
        self.r1 = (self.n1 - 1.0) / self.g
        self.x2 = rows.mag2 - self.b
        c2 = self.x2 @ self.m.T
        n2 = np.sqrt(np.einsum("ij,ij->i", c2, c2))
        with np.errstate(invalid="ignore", divide="ignore"):
            xs = np.clip(np.einsum("ij,ij->i", rows.down2, c2) / n2, -_XMAX, _XMAX)
            self.r2 = np.arcsin(xs) - p[-1]
        self.c2, self.n2 = c2, n2


def _field_residuals(p, spec: Spec, mag, down=None):
    """``r1`` on ``mag`` and, with ``down``, ``r2`` on the same rows (as :func:`residual_parts`)."""
    b, m, mu = unpack(p, spec)
    c = (mag - b) @ m.T
    n = np.sqrt(np.einsum("ij,ij->i", c, c))
    if down is None:
        return (n - 1.0) / gain(m)
    with np.errstate(invalid="ignore", divide="ignore"):
        x = np.clip(np.einsum("ij,ij->i", down, c) / n, -_XMAX, _XMAX)
        return np.arcsin(x) - p[-1]


#: ``dM/dp`` of the models whose ``M`` is linear in the parameters: exact constants
#: (rows: the 9 entries of ``M``; columns: the parameters, ``delta`` last).
_LINEAR = ("none", "offset", "diagonal", "full")


def _linear_derivatives(spec: Spec):
    """``(db/dp, dM/dp, dmu/dp)`` of a linear model: constants, made once per model (read-only)."""
    return _LINEAR_DERIVS[spec.model]


def _make_linear_derivatives(spec: Spec):
    k = {"none": 0, "offset": 3, "diagonal": 3, "full": 3}[spec.model]
    n = spec.n_params + 1
    jb = np.zeros((3, n))
    jm = np.zeros((9, n))
    if k:
        jb[:, :3] = np.eye(3)
    if spec.model in ("none", "offset"):
        jm[[0, 4, 8], k] = 1.0
    elif spec.model == "diagonal":
        jm[[0, 4, 8], [3, 4, 5]] = 1.0
    else:
        for col, (i, j) in enumerate(zip(*_IU)):
            jm[3 * i + j, 3 + col] = 1.0
            jm[3 * j + i, 3 + col] = 1.0
    jmu = np.zeros(n)
    jmu[-1] = 1.0
    for a in (jb, jm, jmu):
        a.flags.writeable = False
    return jb, jm, jmu


_LINEAR_DERIVS = {name: _make_linear_derivatives(Spec(name)) for name in _LINEAR}


def _chain_linear(spec: Spec, gv, x, m, out) -> None:
    """``d(gv . M x)/dp`` minus the offset part into ``out`` (zeroed), for the linear models."""
    if spec.model != "none":
        np.matmul(gv, -m, out=out[:, :3])
    if spec.model in ("none", "offset"):
        out[:, 0 if spec.model == "none" else 3] = np.einsum("ij,ij->i", gv, x)
    elif spec.model == "diagonal":
        np.multiply(gv, x, out=out[:, 3:6])
    else:
        for col, (i, j) in enumerate(zip(*_IU)):
            np.multiply(gv[:, i], x[:, j], out=out[:, 3 + col])
            if i != j:
                out[:, 3 + col] += gv[:, j] * x[:, i]


def _derivatives(p, spec: Spec):
    """``(db/dp, dM/dp, dmu/dp)`` at ``p``: exact constants for the linear models."""
    if spec.model in _LINEAR and not spec.align:
        return _linear_derivatives(spec)
    return _param_derivatives(p, spec)


def _scaled_rows_kernel(p, spec: Spec, sub: _Rows, s1: float, sa: float, want_jac: bool):
    """:func:`_scaled_rows` by the compiled kernel (:mod:`ecompass.fit.rows_kernel`).

    The solver asks for the Jacobian at the point it has just evaluated, so that
    evaluation's residuals are kept (``sub.last``) and not computed again.
    """
    key = (np.asarray(p, float).tobytes(), s1, sa)
    if sub.last is not None and sub.last[0] == key:
        b, m, g, w, r, r2 = sub.last[1]
    else:
        b, m, _ = unpack(p, spec)
        g = gain(m)
        w = float(np.sqrt(sa * sa + (s1 * g) ** 2))        # dip_scale(m, s1, sa)
        r = sub.kernel.residuals(b, m, p[-1], g, s1)
        n1 = len(sub.mag1)
        r2 = r[n1:].copy()
        r[n1:] /= w
        sub.last = (key, (b, m, g, w, r, r2))
    if not want_jac:
        return r.copy()
    jb, jm, _ = _derivatives(p, spec)
    dg = (g / 3.0) * (np.linalg.inv(m).T.ravel() @ jm)      # d det^(1/3) = g/3 tr(M^-1 dM)
    dw = (s1 * s1 * g / w) * dg
    return r.copy(), sub.kernel.jacobian(b, m, p[-1], g, s1, w, r2, jb, jm, dg, dw)


def _scaled_rows(p, spec: Spec, sub: _Rows, s1: float, sa: float, want_jac: bool = False):
    if rows_kernel.available():
        return _scaled_rows_kernel(p, spec, sub, s1, sa, want_jac)
    e = sub.evaluate(p, spec)
    m, g = e.m, e.g
    w = float(np.sqrt(sa * sa + (s1 * g) ** 2))        # dip_scale(m, s1, sa)
    r = np.concatenate([e.r1 / s1, e.r2 / w])
    if not want_jac:
        return r
    k1 = len(e.r1)
    out = np.zeros((k1 + len(e.r2), len(e.p)))
    o1, o2 = out[:k1], out[k1:]
    if spec.model in _LINEAR and not spec.align:
        jb, jm, jmu = _linear_derivatives(spec)

        def chain(gv, x, o):
            _chain_linear(spec, gv, x, m, o)
    else:
        jb, jm, jmu = _param_derivatives(p, spec)

        def chain(gv, x, o):
            dm = (gv[:, :, None] * x[:, None, :]).reshape(len(x), 9)
            o[:] = dm @ jm - (gv @ m) @ jb
    dg = (g / 3.0) * (np.linalg.inv(m).T.ravel() @ jm)      # d det^(1/3) = g/3 tr(M^-1 dM)
    cols = np.flatnonzero(dg)              # only M's parameters change the gain
    n1 = np.where(e.n1 > 0, e.n1, 1.0)
    chain(e.c1 / n1[:, None], e.x1, o1)
    o1 *= 1.0 / (g * s1)
    o1[:, cols] -= np.outer((n1 - 1.0) / (g * g * s1), dg[cols])
    n2 = np.where(e.n2 > 0, e.n2, 1.0)
    u2 = e.c2 / n2[:, None]
    dd = np.clip(np.einsum("ij,ij->i", sub.down2, u2), -_XMAX, _XMAX)
    g2 = (sub.down2 - dd[:, None] * u2) / (n2 * np.sqrt(1.0 - dd * dd))[:, None]
    chain(g2, e.x2, o2)
    o2[:, -1] -= jmu[-1]                   # d(-delta)/dp: the last column only
    # w depends on the gain: d(r2/w) = dr2/w - r2 dw / w^2
    dw = (s1 * s1 * g / w) * dg
    o2 *= 1.0 / w
    o2[:, cols] -= np.outer(e.r2 / (w * w), dw[cols])
    return r, out


def _solve(p0, spec, prob, s1, sa, w1, w2, priors, loss, f_scale, max_nfev, sub=None):
    if sub is None:
        rows1 = np.flatnonzero(w1)
        rows2 = np.flatnonzero(w2 & prob.use_dip)
        sub = _Rows(prob, rows1, rows2)

    if not _prior_rows(p0, spec, priors).size:
        # No prior rows (whether there are any depends on the priors and the model, not on p).
        def fun(p):
            return _scaled_rows(p, spec, sub, s1, sa)

        def jac(p):
            return _scaled_rows(p, spec, sub, s1, sa, want_jac=True)[1]
    else:
        def fun(p):
            return np.concatenate([_scaled_rows(p, spec, sub, s1, sa), _prior_rows(p, spec, priors)])

        def jac(p):
            _, j = _scaled_rows(p, spec, sub, s1, sa, want_jac=True)
            jp = _prior_jac(p, spec, priors)
            return j if jp is None else np.vstack([j, jp])

    fast = gauss_newton.solve(fun, jac, p0, loss=loss, f_scale=f_scale, max_nfev=max_nfev)
    if fast is not None:
        return fast[0], fast[1] > 0
    from scipy.optimize import least_squares

    res = least_squares(fun, p0, jac=jac, loss=loss, f_scale=f_scale, method="trf",
                        x_scale="jac", max_nfev=max_nfev)
    return res.x, bool(res.success)


def noise_scales(p, spec: Spec, prob: Problem, rows1=None, rows2=None, robust: bool = True):
    """``(s1, sa, s2)``: noise of ``r1`` (Gauss), accelerometer part and total of ``r2`` (radians).

    Robust (median absolute deviation) or RMS over the given rows.
    """
    r1, r2 = residual_parts(p, spec, prob)
    a1 = r1 if rows1 is None else r1[rows1]
    a2 = r2[prob.use_dip] if rows2 is None else r2[rows2]
    return _scales(a1, a2, p, spec, robust)


def _scales(a1, a2, p, spec: Spec, robust: bool = True):
    """:func:`noise_scales` of the residuals ``a1`` (``r1``) and ``a2`` (``r2``) of the rows they are taken over."""
    if robust:
        s1 = mad_sigma(a1)
        s2 = mad_sigma(a2) if len(a2) else 0.0
    else:
        s1 = float(np.sqrt(np.mean(a1 ** 2))) if len(a1) else 0.0
        s2 = float(np.sqrt(np.mean(a2 ** 2))) if len(a2) else 0.0
    s1 = max(s1, _MIN_SIGMA * 0.1)
    _, m, _ = unpack(p, spec)
    if not len(a2):
        return s1, 1.0, 1.0
    s2 = max(s2, _MIN_SIGMA)
    field_part = s1 * gain(m)
    sa = float(np.sqrt(max(s2 * s2 - field_part ** 2, (0.2 * s2) ** 2)))
    return s1, sa, s2


def refine(prob: Problem, spec: Spec, p0: np.ndarray, priors: Priors | None = None,
           robust: bool = True, max_nfev: int = 60, params_only: bool = False) -> GeometricFit:
    """Robust geometric refinement from start values ``p0``.

    1. Noise scales of ``r1`` and ``r2`` from the median absolute deviation
       at the start.
    2. A Huber-loss fit (disturbed samples pull with bounded force).
    3. Samples beyond 4.5 robust standard deviations are rejected, scales
       re-estimated, and an ordinary least-squares fit is run on the rest
       (fully efficient for the Gaussian inliers).

    Parameters
    ----------
    prob : Problem
        Raw field (Gauss), unit gravity, rows allowed in the dip residual.
    spec : Spec
    p0 : numpy.ndarray
        Start values (see :func:`pack`).
    priors : Priors, optional
    robust : bool
        Use the robust loss and rejection (otherwise plain least squares).
    max_nfev : int
        Function evaluations per stage.
    params_only : bool
        Return only the parameter vector (skips the covariance; for refits
        whose parameters alone are used, such as the held-out folds).

    Returns
    -------
    GeometricFit (or numpy.ndarray with ``params_only``)
    """
    n = len(prob.mag)
    use_dip = prob.use_dip
    p = np.asarray(p0, float)
    s1, sa, s2 = noise_scales(p, spec, prob)
    all1 = np.ones(n, bool)
    if robust:
        p, _ = _solve(p, spec, prob, s1, sa, all1, use_dip, priors, "huber", 2.0, max_nfev)
        r1, r2 = residual_parts(p, spec, prob)
        s1, sa, s2 = noise_scales(p, spec, prob)
        in1 = np.abs(r1 - median(r1)) < REJECT_SIGMA * s1
        # A sample disturbed in magnitude is not trusted for the dip either.
        in2 = use_dip & in1 & (np.abs(np.nan_to_num(r2, nan=np.inf)) < REJECT_SIGMA * s2)
    else:
        in1 = all1
        in2 = use_dip.copy()
    p, success = _solve(p, spec, prob, s1, sa, in1, in2, priors, "linear", 1.0, max_nfev)
    if params_only:
        return p
    rows1, rows2 = np.flatnonzero(in1), np.flatnonzero(in2)
    s1n, san, s2n = noise_scales(p, spec, prob, rows1, rows2, robust=False)
    _, j = scaled(p, spec, prob, s1n, san, rows1, rows2, want_jac=True)
    jtj = j.T @ j
    jp = _prior_jac(p, spec, priors)
    if jp is not None:
        jtj += jp.T @ jp
    cov = covariance_from_normal(jtj)
    rss = float(np.sum(scaled(p, spec, prob, s1n, san, rows1, rows2) ** 2))
    return GeometricFit(p, spec, s1n, s2n, in1, in2, cov, rss, success, sigma_accel=san)


def refit(prob: Problem, rows: np.ndarray, dip_rows: np.ndarray, spec: Spec, p0: np.ndarray,
          priors: Priors | None = None, max_nfev: int = 60, start=None) -> np.ndarray:
    """The parameters of ``refine(sub, spec, p0, priors, robust=False, max_nfev, params_only=True)`` for the
    subset ``sub`` of ``prob`` whose magnitude rows are ``rows`` and dip rows ``dip_rows`` (indices into
    ``prob``, ``dip_rows`` those of ``rows`` that enter ``r2``, in the same order).

    The rows are gathered from ``prob`` once. ``start`` is ``residual_parts(p0, spec, prob)``: each row's
    residuals do not depend on the other rows, so the noise scales at the start are taken from them
    (a problem refitted on several subsets, as the held-out folds are, evaluates them once).
    """
    if start is None:
        sub = Problem(take_rows(prob.mag, rows), take_rows(prob.down, rows), np.isin(rows, dip_rows))
        s1, sa, _ = noise_scales(p0, spec, sub)
    else:
        s1, sa, _ = _scales(start[0][rows], start[1][dip_rows], p0, spec)
    sub_rows = _Rows(None, None, None, (take_rows(prob.mag, rows), take_rows(prob.mag, dip_rows),
                                        take_rows(prob.down, dip_rows)))
    return _solve(np.asarray(p0, float), spec, None, s1, sa, None, None, priors, "linear", 1.0, max_nfev,
                  sub_rows)[0]


def _prior_jac(p, spec: Spec, priors: Priors | None):
    """Jacobian of the prior rows (forward differences), or ``None`` without priors."""
    pr = _prior_rows(p, spec, priors)
    if not pr.size:
        return None
    jp = np.zeros((pr.size, len(p)))
    for k in range(len(p)):
        h = 1e-7 * max(1.0, abs(p[k]))
        q = np.array(p, float)
        q[k] += h
        jp[:, k] = (_prior_rows(q, spec, priors) - pr) / h
    return jp
