"""Motor interference: the field change per amp of battery current, or per unit of throttle.

The current in the power wiring adds a field that moves with the vehicle, in
proportion to the current (or, less exactly, to the throttle). In body axes and
Gauss, after the axis map::

    m_raw = m_earth_raw + k u
    m_cal = M (m_raw - b - k u)

with ``u`` the battery current (A) or the throttle (0..1) and ``k`` the
interference per unit of ``u`` in the raw field (Gauss/A or Gauss per unit
throttle). ``k`` is fitted jointly with the parameters the static model freed
(``b`` and, for ``diagonal``/``full``, ``M``), on the same two residuals as the
static fit: the calibrated field magnitude is constant, and so is the angle
between gravity and the field on quasi-static samples. The field strength is
held at the static fit's value so that ``M`` keeps its scale; the inclination
is a free parameter. Both residuals are divided by their own noise, re-estimated
after a first robust pass; the parameter uncertainty is the covariance of the
second, ordinary least-squares pass.

``u`` has to vary while the vehicle turns: a constant current is a hard-iron
offset and cannot be told apart from ``b``. The fit refuses (with the reason)
when ``u`` barely varies.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from ..errors import UserError
from .static import static_mask, unit_down

KINDS = ("current", "throttle")
UNITS = {"current": "A", "throttle": "throttle (0..1)"}
#: Static models and which of their parameters the joint fit refines.
FREE = {"none": (False, None), "2d": (False, None), "note-2d": (False, None), "offset": (True, None),
        "diagonal": (True, "diagonal"), "full": (True, "full")}
#: Samples used by the nonlinear fit (thinned evenly in time; enough for the noise to dominate).
MAX_SAMPLES = 6000
#: ``u`` must span at least this fraction of its largest value, and this many units.
MIN_SPAN_FRACTION = 0.2
MIN_SPAN = {"current": 1.0, "throttle": 0.05}
#: Motors count as running above this fraction of the 95th percentile of ``u`` (the hover value is
#: the median of ``u`` there).
RUNNING_FRACTION = 0.25
OUTLIER_SIGMA = 4.5
#: Trust region of the joint fit around the static calibration: offsets within this (Gauss),
#: relative matrix changes within this, interference at most this many field strengths at the
#: largest ``u``.
BOUND_OFFSET_G = 0.25
BOUND_MATRIX = 0.3
BOUND_FIELDS = 2.0


class MotorRefused(UserError):
    """The log cannot determine the interference (``u`` does not vary, too few samples)."""


@dataclass
class MotorFit:
    """A fitted motor interference and the static calibration refined with it.

    Attributes
    ----------
    kind : {"current", "throttle"}
    coefficients : numpy.ndarray, shape (3,)
        ``k``: raw-field change per unit of ``u``, Gauss/A or Gauss per unit throttle, body axes.
    sigma : numpy.ndarray, shape (3,)
        1-sigma uncertainty of ``k``, same units.
    offset : numpy.ndarray, shape (3,)
        ``b`` refined jointly with ``k``, Gauss.
    matrix : numpy.ndarray, shape (3, 3)
        ``M`` refined jointly with ``k``.
    static_offset, static_matrix : numpy.ndarray
        The static calibration the fit started from.
    field_strength : float
        Gauss (held at the static fit's value).
    inclination_deg : float
        Fitted dip angle, degrees, down positive.
    samples : int
        Samples in the fit.
    u_min, u_max, u_hover : float
        Range of ``u`` and its median while the motors run (units of ``u``).
    residual_before_pct, residual_after_pct : float
        RMS of ``|m_cal| - F`` relative to ``F`` with the static calibration
        alone and with the interference removed, %.
    joint : str
        What was fitted with ``k``: ``"offset"``, ``"offset+diagonal"``,
        ``"offset+matrix"`` or ``"k only"`` (static calibration kept).
    """

    kind: str
    coefficients: np.ndarray
    sigma: np.ndarray
    offset: np.ndarray
    matrix: np.ndarray
    static_offset: np.ndarray
    static_matrix: np.ndarray
    field_strength: float
    inclination_deg: float
    samples: int
    u_min: float
    u_max: float
    u_hover: float
    residual_before_pct: float
    residual_after_pct: float
    joint: str
    notes: list = field(default_factory=list)

    @property
    def unit(self) -> str:
        return UNITS[self.kind]

    def interference(self, u: float) -> np.ndarray:
        """The calibrated-field change at ``u`` (``M k u``), Gauss, body axes."""
        return np.asarray(self.matrix) @ np.asarray(self.coefficients) * float(u)

    def interference_pct(self, u: float | None = None) -> float:
        """``|M k u|`` relative to the field strength, % (default ``u``: its largest value in the log).

        ArduPilot's ``compassmot`` reports the same ratio at full throttle or current.
        """
        u = self.u_max if u is None else u
        return float(100.0 * np.linalg.norm(self.interference(u)) / self.field_strength)

    def heading_error_deg(self, u: float | None = None) -> float:
        """Largest heading error over all headings of a level vehicle from the interference at ``u``.

        A fixed body-frame vector ``delta`` added to a horizontal field of
        strength ``H`` turns it by at most ``asin(|delta_h| / H)``, where
        ``delta_h`` is its horizontal part (default ``u``: the hover value);
        when ``|delta_h| >= H`` the sum points anywhere at some heading: 180 deg.
        """
        u = self.u_hover if u is None else u
        d = self.interference(u)
        h = self.field_strength * np.cos(np.radians(self.inclination_deg))
        dh = float(np.hypot(d[0], d[1]))
        if not h > 0:
            return float("nan")
        return 180.0 if dh >= h else float(np.degrees(np.arcsin(dh / h)))

    def to_dict(self) -> dict:
        """JSON-ready form for the calibration file (``details.motor``)."""
        f = lambda v: [float(x) for x in np.asarray(v).ravel()]  # noqa: E731
        return {
            "kind": self.kind, "unit": self.unit,
            "apply": "m_cal = M (m_raw - b - k u), u = battery current (A) or throttle (0..1)",
            "k_gauss_per_unit": f(self.coefficients), "k_sigma_gauss_per_unit": f(self.sigma),
            "static_offset": f(self.static_offset), "static_matrix": np.asarray(self.static_matrix).tolist(),
            "inclination_deg": float(self.inclination_deg), "samples": int(self.samples),
            "u_min": float(self.u_min), "u_max": float(self.u_max), "u_hover": float(self.u_hover),
            "interference_pct_at_max": self.interference_pct(),
            "heading_error_at_hover_deg": self.heading_error_deg(),
            "residual_before_pct": float(self.residual_before_pct),
            "residual_after_pct": float(self.residual_after_pct), "joint": self.joint,
            "notes": list(self.notes),
        }

    def lines(self) -> list:
        """Report lines."""
        k_mg = np.asarray(self.coefficients) * 1000.0
        s_mg = np.asarray(self.sigma) * 1000.0
        per = "A" if self.kind == "current" else "unit throttle"
        out = [f"motor ({self.kind}): k = [{', '.join(f'{a:+.3f}' for a in k_mg)}] mG per {per} "
               f"(+/- [{', '.join(f'{a:.3f}' for a in s_mg)}], 1 sigma), raw field, body axes; "
               f"fitted jointly with {self.joint} on {self.samples} samples",
               f"motor: {self.kind} {self.u_min:.3g}..{self.u_max:.3g}, hover {self.u_hover:.3g}; interference "
               f"{self.interference_pct():.1f} % of the field at {self.u_max:.3g}, heading error up to "
               f"{self.heading_error_deg():.2f} deg at hover (level); residual {self.residual_before_pct:.2f} % "
               f"without it -> {self.residual_after_pct:.2f} % with it"]
        out += ["motor: " + n for n in self.notes]
        return out


def hover_value(u: np.ndarray) -> float:
    """Median of ``u`` while the motors run (above a quarter of its 95th percentile)."""
    u = np.asarray(u, float)
    u = u[np.isfinite(u)]
    if u.size == 0:
        return float("nan")
    top = float(np.percentile(u, 95))
    run = u[u > RUNNING_FRACTION * top] if top > 0 else u
    return float(np.median(run if run.size else u))


def _thin(n: int, most: int) -> np.ndarray:
    return np.arange(n) if n <= most else np.unique(np.linspace(0, n - 1, most).round().astype(int))


def _unpack(p, free_b, free_m, b0, m0):
    k = p[0:3]
    delta = p[3]
    i = 4
    b = b0
    if free_b:
        b = p[i:i + 3]
        i += 3
    m = m0
    if free_m == "diagonal":
        m = m0 @ np.diag(1.0 + p[i:i + 3])
    elif free_m == "full":
        a = p[i:i + 6]
        s = np.array([[a[0], a[1], a[2]], [a[1], a[3], a[4]], [a[2], a[4], a[5]]])
        m = m0 @ (np.eye(3) + s)
    return k, delta, b, m


def _residuals(p, mag, u, d_unit, static, f0, sig_f, sig_a, free_b, free_m, b0, m0, free_f=False):
    k, delta, b, m = _unpack(p, free_b, free_m, b0, m0)
    c = (mag - b - np.outer(u, k)) @ m.T
    n = np.linalg.norm(c, axis=1)
    r1 = (n - _field(p, f0, free_f)) / sig_f
    dip = np.arcsin(np.clip(np.einsum("ij,ij->i", d_unit[static], c[static]) / n[static], -1.0, 1.0))
    r2 = (dip - delta) / sig_a
    return np.concatenate([r1, r2])


def _field(p, f0: float, free_f: bool) -> float:
    """The field strength of parameters ``p`` (the last one scales it when it is free), Gauss."""
    return f0 * (1.0 + p[-1]) if free_f else f0


def _robust_sigma(r: np.ndarray) -> float:
    r = r[np.isfinite(r)]
    if r.size == 0:
        return float("nan")
    return float(1.4826 * np.median(np.abs(r - np.median(r))))


def fit_motor(down: np.ndarray, mag: np.ndarray, u: np.ndarray, kind: str, offset: np.ndarray,
              matrix: np.ndarray, field_strength: float, model: str = "full",
              gyro: np.ndarray | None = None, free_field: bool = False) -> MotorFit:
    """Fit the motor interference ``k``, refining the static calibration with it.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, g, body axes.
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss, body axes.
    u : numpy.ndarray, shape (N,)
        Battery current, A (``kind="current"``), or throttle, 0..1
        (``kind="throttle"``), at the magnetometer sample times.
    kind : {"current", "throttle"}
    offset : numpy.ndarray, shape (3,)
        Static hard iron ``b``, Gauss.
    matrix : numpy.ndarray, shape (3, 3)
        Static ``M``.
    field_strength : float
        Field strength of the static fit, Gauss.
    model : str
        The static model; decides which of its parameters are refined (see :data:`FREE`).
    gyro : numpy.ndarray, shape (N, 3), optional
        Body rates, rad/s (quasi-static gating).
    free_field : bool
        Fit the field strength too, starting from ``field_strength`` (only
        when ``M`` is held: ``model`` ``none``, ``offset``, ``2d``). For a
        field already calibrated elsewhere (an autopilot's corrected field),
        whose strength measured with the interference in it is not the
        strength without it.

    Returns
    -------
    MotorFit

    Raises
    ------
    MotorRefused
        When ``u`` does not vary enough or too few samples are usable.
    """
    if kind not in KINDS:
        raise UserError(f"--motor {kind!r}: use current or throttle")
    down = np.asarray(down, float)
    mag = np.asarray(mag, float)
    u = np.asarray(u, float).reshape(-1)
    ok = np.all(np.isfinite(down), axis=1) & np.all(np.isfinite(mag), axis=1) & np.isfinite(u)
    what = "battery current" if kind == "current" else "throttle"
    if ok.sum() < 50:
        raise MotorRefused(f"only {int(ok.sum())} samples have both a field reading and the {what}; "
                           "the interference fit needs at least 50")
    idx = np.flatnonzero(ok)[_thin(int(ok.sum()), MAX_SAMPLES)]
    d, m_raw, uu = down[idx], mag[idx], u[idx]
    g = None if gyro is None else np.asarray(gyro, float)[idx]
    lo, hi = float(np.percentile(uu, 2)), float(np.percentile(uu, 98))
    span = hi - lo
    if span < max(MIN_SPAN[kind], MIN_SPAN_FRACTION * max(abs(hi), abs(lo))):
        raise MotorRefused(f"the {what} stays within {lo:.3g}..{hi:.3g} (2nd-98th percentile); a steady {what} "
                           "cannot be told from hard iron: record a log where it varies (throttle up and down "
                           "while turning)")
    static = static_mask(d, g)
    if static.sum() < 20:
        static = np.ones(len(d), bool)     # no quasi-static samples: the magnitude residual alone
    du = unit_down(d)
    free_b, free_m = FREE.get(model, (True, None))
    if free_field and free_m is not None:
        raise ValueError("free_field needs a model whose matrix is held (its scale would trade with the field)")
    b0 = np.asarray(offset, float)
    m0 = np.asarray(matrix, float)
    f0 = float(field_strength)
    c0 = (m_raw - b0) @ m0.T
    n0 = np.linalg.norm(c0, axis=1)
    dip0 = np.arcsin(np.clip(np.einsum("ij,ij->i", du, c0) / n0, -1.0, 1.0))
    p0 = np.zeros(4 + (3 if free_b else 0) + {None: 0, "diagonal": 3, "full": 6}[free_m] + int(free_field))
    p0[3] = float(np.median(dip0[static]))
    if free_b:
        p0[4:7] = b0
    sig_f = max(_robust_sigma(n0 - f0), 1e-6 * f0)
    sig_a = max(_robust_sigma(dip0[static] - p0[3]), 1e-6)
    args = dict(mag=m_raw, u=uu, d_unit=du, f0=f0, free_b=free_b, free_m=free_m, b0=b0, m0=m0, free_f=free_field)
    # A trust region around the static solution: the magnitude residual alone has degenerate
    # minima (a huge offset that M shrinks to a constant vector), which the bounds exclude.
    k_max = BOUND_FIELDS * f0 / max(float(np.max(np.abs(uu))), 1e-9)
    lo_b = [-k_max] * 3 + [-np.pi / 2]
    hi_b = [k_max] * 3 + [np.pi / 2]
    if free_b:
        lo_b += list(b0 - BOUND_OFFSET_G)
        hi_b += list(b0 + BOUND_OFFSET_G)
    nm = len(p0) - len(lo_b) - int(free_field)
    lo_b += [-BOUND_MATRIX] * nm + [-0.5] * int(free_field)
    hi_b += [BOUND_MATRIX] * nm + [0.5] * int(free_field)
    bounds = (np.array(lo_b), np.array(hi_b))
    keep = np.ones(len(d), bool)
    p = p0
    for robust in (True, False):
        def fun(q, keep=keep, sig_f=sig_f, sig_a=sig_a):
            return _resid_masked(q, args, keep, static, sig_f, sig_a)

        sol = least_squares(fun, np.clip(p, bounds[0] + 1e-12, bounds[1] - 1e-12), method="trf",
                            loss="huber" if robust else "linear", f_scale=2.0, x_scale="jac", bounds=bounds)
        p = sol.x
        # New noise levels from this pass; outliers beyond 4.5 sigma leave the final pass.
        k, delta, b, m = _unpack(p, free_b, free_m, b0, m0)
        c = (m_raw - b - np.outer(uu, k)) @ m.T
        n = np.linalg.norm(c, axis=1)
        dip = np.arcsin(np.clip(np.einsum("ij,ij->i", du, c) / n, -1.0, 1.0))
        f = _field(p, f0, free_field)
        sig_f = max(_robust_sigma(n - f), 1e-6 * f)
        sig_a = max(_robust_sigma(dip[static] - delta), 1e-6)
        if robust:
            keep = (np.abs(n - f) < OUTLIER_SIGMA * sig_f) & ~(static & (np.abs(dip - delta) > OUTLIER_SIGMA * sig_a))
    j = sol.jac
    dof = max(1, j.shape[0] - j.shape[1])
    chi2 = float(np.sum(sol.fun ** 2)) / dof
    try:
        cov = np.linalg.inv(j.T @ j) * chi2
        sigma = np.sqrt(np.clip(np.diag(cov)[:3], 0.0, None))
    except np.linalg.LinAlgError:
        sigma = np.full(3, np.inf)
    k, delta, b, m = _unpack(p, free_b, free_m, b0, m0)
    before = float(100.0 * np.sqrt(np.mean((n0[keep] - f0) ** 2)) / f0)
    after = float(100.0 * np.sqrt(np.mean((n[keep] - f) ** 2)) / f)
    joint = {(False, None): "k only (static calibration kept)", (True, None): "offset",
             (True, "diagonal"): "offset+diagonal", (True, "full"): "offset+matrix"}[(free_b, free_m)]
    notes = []
    at_bound = np.isclose(p, bounds[0], rtol=0, atol=1e-9) | np.isclose(p, bounds[1], rtol=0, atol=1e-9)
    if at_bound.any():
        notes.append("the joint fit reached the edge of its trust region around the static calibration "
                     "(offsets within 0.25 G, matrix within 30 %): the data do not determine the joint solution")
    z = np.abs(k) / np.where(sigma > 0, sigma, np.inf)
    if np.all(z < 3.0):
        notes.append("no component of k stands out of its uncertainty (all below 3 sigma): no interference "
                     "is detected at this precision")
    if (~keep).any():
        notes.append(f"{int((~keep).sum())} samples beyond {OUTLIER_SIGMA} sigma left out of the final pass")
    return MotorFit(kind, k, sigma, b, m, b0, m0, f, float(np.degrees(delta)), int(keep.sum()),
                    float(np.min(uu)), float(np.max(uu)), hover_value(uu), before, after, joint, notes)


def _resid_masked(q, args, keep, static, sig_f, sig_a):
    a = dict(args)
    a["mag"], a["u"], a["d_unit"] = args["mag"][keep], args["u"][keep], args["d_unit"][keep]
    return _residuals(q, static=static[keep], sig_f=sig_f, sig_a=sig_a, **a)


def apply_motor(mag: np.ndarray, u: np.ndarray, offset: np.ndarray, matrix: np.ndarray,
                coefficients: np.ndarray) -> np.ndarray:
    """``m_cal = M (m_raw - b - k u)``.

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss, body axes.
    u : numpy.ndarray, shape (N,)
        Current (A) or throttle (0..1).
    offset : numpy.ndarray, shape (3,)
        Gauss.
    matrix : numpy.ndarray, shape (3, 3)
    coefficients : numpy.ndarray, shape (3,)
        Gauss per unit of ``u``.
    """
    u = np.asarray(u, float).reshape(-1)
    return (np.asarray(mag, float) - np.asarray(offset, float) - np.outer(u, coefficients)) @ np.asarray(matrix).T
