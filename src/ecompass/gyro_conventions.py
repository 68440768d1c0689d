"""Gyro conventions: units, axes and handedness, and the time offset, from the data.

The accelerometer and the calibrated magnetometer give the orientation
sample by sample (the static compass, :func:`ecompass.quaternion.from_triad`).
Between two samples ``L`` apart its change is a rotation whose vector, in
body axes, equals the integrated body rate ``∫ω dt``. Comparing the two:

- the ratio of their lengths is the gyro's unit (1 for rad/s, pi/180 for deg/s);
- the best signed permutation taking one onto the other is the gyro's axis
  map relative to the accelerometer (a reflection means the handedness differs);
- the lag that best aligns the rate series is the gyro's time offset.

Only windows where the accelerometer reads about 1 g at both ends are used
(linear acceleration corrupts the static orientation), with a clear rotation.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from itertools import permutations, product

import numpy as np

from .median import median
from .quaternion import from_triad
from .rows import row_finite, row_norm

UNITS = {"rad/s": 1.0, "deg/s": np.pi / 180.0}
#: Window between the two static orientations compared, seconds.
WINDOW_S = 0.5
#: Accelerometer magnitude tolerance for a usable end of a window, g.
ACCEL_TOL_G = 0.1
#: Field strength tolerance (fraction of the median) for a usable end of a window.
MAG_TOL = 0.1
#: Rotation of a window (degrees) to be used: big enough above noise, small enough for the rotation vector.
MIN_TURN_DEG, MAX_TURN_DEG = 15.0, 90.0
MIN_WINDOWS = 30
#: Median angle (degrees) between the static rotation and the integrated gyro over the windows, above which
#: the gyro is not this recording's: BROAD 01's and the demo's own gyro give 12 deg, BROAD 01's gyro taken
#: from 10 % or 50 % further into the log 77-84 deg (uncorrelated rotations).
MAX_AXIS_ANGLE_DEG = 45.0
#: Window of the static rate compared with the gyro for the offset, seconds.
OFFSET_WINDOW_S = 0.1
#: Windows the offset estimate uses at most (evenly thinned), and at least (turning faster than 5 deg/s).
MAX_OFFSET_WINDOWS, MIN_OFFSET_WINDOWS = 3000, 200
#: Lags searched for the gyro time offset, seconds.
MAX_OFFSET_S = 0.25
#: Offsets smaller than this (seconds, and than two samples) are not applied: on BROAD, with
#: synchronised sensors, the estimate scatters by about 10 ms.
SIGNIFICANT_OFFSET_S = 0.02
#: Lags searched (seconds) when the gyro's rows may be shifted by more than MAX_OFFSET_S (an estimate at
#: that bound, or a gyro that does not turn as the data do): a table from a logger whose clock started
#: apart. Only searched then; a shift is taken as found when it brings the median axis angle
#: (see MAX_AXIS_ANGLE_DEG) within that bound and below LAG_GAIN times the unshifted one. BROAD 01's gyro
#: moved by 0.3-30 s: 19-86 deg unshifted, 12.3 deg at the lag found (its own gyro: 12.3).
WIDE_OFFSET_S, LAG_GAIN = 60.0, 0.7
#: The largest --gyro-offset taken (seconds, :func:`ecompass.pipeline.parse_gyro_offset`).
GIVEN_OFFSET_MAX_S = 5.0


@dataclass
class GyroConventions:
    """What was found (or given) about the gyro.

    Attributes
    ----------
    units : str
        ``rad/s`` or ``deg/s``.
    scale_observed : float or None
        Median ratio of static rotation to integrated gyro, radians per file unit.
    axes_found : str or None
        Signed permutation taking the gyro (as mapped) onto the static
        rotation; ``x,y,z`` when they agree.
    handedness_ok : bool or None
    offset_s : float or None
        Estimated gyro time offset, seconds (positive: the gyro lags).
    offset_applied : bool
    windows : int
        Windows compared.
    messages : list of str
    held : numpy.ndarray of bool, shape (N,), or None
        Rows that an applied offset moves past the gyro table's first or last reading, which
        :func:`shift` holds there (:func:`held_rows`); None when no offset is applied.
    """

    units: str
    scale_observed: float | None = None
    axes_found: str | None = None
    handedness_ok: bool | None = None
    offset_s: float | None = None
    offset_applied: bool = False
    windows: int = 0
    messages: list = field(default_factory=list)
    held: np.ndarray | None = None


def _rotvec(r: np.ndarray) -> np.ndarray:
    """Rotation vectors (radians) of rotation matrices (M, 3, 3)."""
    c = np.clip((np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    v = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], 1) / 2.0
    return _rotvec_finish(c, v)


def _rotvec_finish(c: np.ndarray, v: np.ndarray) -> np.ndarray:
    """:func:`_rotvec` from its arccos argument ``c`` (M,) and half differences ``v`` (M, 3)."""
    ang = np.arccos(c)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(ang > 1e-9, ang / np.sin(np.maximum(ang, 1e-12)), 1.0)
    return v * k[:, None]


def relative_rotvec(ra: np.ndarray, rb: np.ndarray) -> np.ndarray:
    """``_rotvec(np.einsum("mji,mjk->mik", ra, rb))``: the rotation vectors (radians, body axes of ``ra``)
    of ``R_a^T R_b`` for stacks of rotation matrices (M, 3, 3); the products, trace and differences in one
    C pass where it is built (einsum's order; arccos and sin stay numpy's)."""
    from . import compiled

    k = compiled.kernel("ecompass_relative_rotation_args")
    if k is None or ra.shape != rb.shape or ra.ndim != 3 or ra.shape[1:] != (3, 3) or not len(ra):
        return _rotvec(np.einsum("mji,mjk->mik", ra, rb))
    ra, rb = np.ascontiguousarray(ra, float), np.ascontiguousarray(rb, float)
    c, v = np.empty(len(ra)), np.empty((len(ra), 3))
    a = compiled.address
    k(len(ra), a(ra), a(rb), a(c), a(v))
    return _rotvec_finish(c, v)


def _matrices(down, mag):
    from .quaternion import matrices

    # earth-from-body matrix: columns are the body axes in earth coordinates.
    return matrices(from_triad(down, mag, "ned"))


class _StaticOrientation:
    """The accelerometer + magnetometer orientation, computed only at the rows asked for."""

    def __init__(self, down, mag):
        self.down, self.mag = np.asarray(down, float), np.asarray(mag, float)
        norm_m = row_norm(self.mag)
        fin = np.isfinite(norm_m)
        self.med = median(norm_m[fin], overwrite=True) if fin.any() else np.nan

    def at(self, idx):
        """``(R, steady)`` at rows ``idx``: earth-from-body matrices, and whether each can be trusted
        (about 1 g, and the field near its usual strength)."""
        d, m = self.down[idx], self.mag[idx]
        r = _matrices(d, m)
        with np.errstate(invalid="ignore"):
            ok = (row_finite(r.reshape(len(r), 9)) & (np.abs(row_norm(d) - 1.0) < ACCEL_TOL_G)
                  & (np.abs(row_norm(m) / self.med - 1.0) < MAG_TOL))
        return r, ok


def static_rotations(t, down, mag, gyro, window_s: float = WINDOW_S, static=None, ts: float | None = None,
                     min_turn_deg: float = MIN_TURN_DEG):
    """Pairs (static rotation vector, integrated gyro) over windows, body axes.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, g.
    mag : numpy.ndarray, shape (N, 3)
        Calibrated field, Gauss.
    gyro : numpy.ndarray, shape (N, 3)
        Body rates in the file's units.
    window_s : float
        Seconds between the two orientations compared.
    static : _StaticOrientation, optional
        The static orientation of ``down`` and ``mag``, when the caller has it already.
    ts : float, optional
        The median time step of ``t`` (seconds), when the caller has it already.
    min_turn_deg : float
        Windows whose static rotation turns less than this (degrees) are left out (and more than
        :data:`MAX_TURN_DEG`).

    Returns
    -------
    theta, gint : numpy.ndarray, shape (M, 3)
        Radians, and file units times seconds.
    turning : int
        Windows whose static rotation is in range, whatever the gyro reads (M counts those where the
        gyro integrates to more than zero).
    """
    t = np.asarray(t, float)
    n = len(t)
    if ts is None:
        ts = median_step(t)
    if n < 3 or not ts > 0:
        return np.zeros((0, 3)), np.zeros((0, 3)), 0
    lag = max(1, int(round(window_s / ts)))
    a = np.arange(0, n - lag, max(1, lag // 2))
    b = a + lag
    # Only the window ends are needed: the static orientation at those rows alone.
    static = _StaticOrientation(down, mag) if static is None else static
    ra, oka = static.at(a)
    rb, okb = static.at(b)
    keep = oka & okb
    a, b, ra, rb = a[keep], b[keep], ra[keep], rb[keep]
    theta = relative_rotvec(ra, rb)              # of R_a^T R_b: body_a from body_b
    # Trapezoidal integral of the rate over each window.
    cum = _trapezoid_cumsum(t, np.asarray(gyro, float))
    gint = cum[b] - cum[a]
    turn = np.degrees(np.linalg.norm(theta, axis=1))
    turning = (turn > min_turn_deg) & (turn < MAX_TURN_DEG)
    keep = turning & (np.linalg.norm(gint, axis=1) > 0)
    return theta[keep], gint[keep], int(np.count_nonzero(turning))


#: Rows the time-free check (:func:`rotation_scale_by_rows`) evaluates the static orientation at, at most.
ROW_CHECK_ROWS = 8000
#: Factors (true seconds per second as read) a time column can be off by: one of s, ms, us, ns for another.
TIME_FACTORS = (1e-9, 1e-6, 1e-3, 1e3, 1e6, 1e9)
#: How close (a ratio) the rotation must come to a factor of 1000 to refuse the times' unit: BROAD 01 read in
#: ms gives 1067, a 1 kHz copy in ms read as seconds 1/931.
TIME_FIT = 1.5
#: Sampling rates (Hz) an IMU log has; a time factor that gives a rate outside them is not the explanation.
PLAUSIBLE_RATE_HZ = (0.5, 20000.0)


def rotation_scale_by_rows(t, gyro, static) -> tuple[float | None, int]:
    """Radians the accelerometer and magnetometer turn per unit of integrated gyro, over windows picked by rows.

    :func:`static_rotations` takes windows of :data:`WINDOW_S` seconds, so a time column in the wrong unit
    leaves it no window (a 200 s log read as 0.2 s) or windows of one row. This check does not trust the
    times for the window: over evenly thinned rows it tries lags of 1, 2, 4, ... rows and keeps the lag with
    the most windows turning :data:`MIN_TURN_DEG`-:data:`MAX_TURN_DEG`. The times enter only the integral.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Times as read, seconds.
    gyro : numpy.ndarray, shape (N, 3)
        Body rates in the file's units.
    static : _StaticOrientation

    Returns
    -------
    scale : float or None
        Median ratio of the static rotation (radians) to the integrated gyro (file units times seconds);
        None with fewer than :data:`MIN_WINDOWS` windows at every lag.
    windows : int
        Windows compared at the lag kept.
    """
    t = np.asarray(t, float)
    n = len(t)
    if n < 3:
        return None, 0
    rows = np.arange(0, n, max(1, n // ROW_CHECK_ROWS))
    r, ok = static.at(rows)
    g = _finite_or_zero(np.asarray(gyro, float))
    with np.errstate(invalid="ignore"):
        dt = np.diff(t)
    cum = np.concatenate([np.zeros((1, 3)), np.nancumsum(0.5 * (g[1:] + g[:-1]) * dt[:, None], axis=0)])
    cum = cum[rows]
    best = (None, 0)
    k = 1
    while k < len(rows) // 4:
        a = np.flatnonzero(ok[:-k] & ok[k:])
        theta = np.linalg.norm(_rotvec(np.einsum("mji,mjk->mik", r[a], r[a + k])), axis=1)
        gint = np.linalg.norm(cum[a + k] - cum[a], axis=1)
        turn = np.degrees(theta)
        use = (turn > MIN_TURN_DEG) & (turn < MAX_TURN_DEG) & (gint > 0)
        m = int(np.count_nonzero(use))
        if m > best[1]:
            best = (median(theta[use] / gint[use], overwrite=True), m)
        k *= 2
    return (best[0], best[1]) if best[1] >= MIN_WINDOWS else (None, best[1])


def time_factor(scale: float, ts: float) -> tuple[float, float, str]:
    """The time factor and gyro unit that best explain ``scale``, and how far from it they leave it.

    Parameters
    ----------
    scale : float
        From :func:`rotation_scale_by_rows`, radians per file unit times second as read.
    ts : float
        Median time step as read, seconds.

    Returns
    -------
    (off, factor, unit)
        ``|log|`` of what is left over, true seconds per second as read (1, or one of :data:`TIME_FACTORS`
        that gives a rate within :data:`PLAUSIBLE_RATE_HZ`), and the gyro unit.
    """
    lo, hi = PLAUSIBLE_RATE_HZ
    factors = [1.0] + [f for f in TIME_FACTORS if ts > 0 and lo <= 1.0 / (ts * f) <= hi]
    return min((abs(np.log(scale / (UNITS[u] * f))), f, u) for f in factors for u in UNITS)


def _check_by_rows(scale, m, ts, units, units_from, time_units, source):
    """Refuse a time column :func:`rotation_scale_by_rows` shows to be in the wrong unit."""
    if (units is not None and _units_off(scale, units) <= np.log(3.0)) or \
            (units is None and min(_units_off(scale, u) for u in UNITS) <= np.log(3.0)):
        return
    off, f, unit = time_factor(scale, ts)
    where = f"over the same rows (median of {m} windows of {MIN_TURN_DEG:.0f}-{MAX_TURN_DEG:.0f} deg, picked by rows)"
    if off <= np.log(TIME_FIT) and f != 1.0:
        from .io.time_units import wrong_time_text

        ratio = scale / UNITS[unit]
        evidence = (f"the gyro ({unit}) integrates {max(ratio, 1 / ratio):.4g} times {'less' if f > 1 else 'more'} "
                    f"rotation than the accelerometer and magnetometer turn {where}")
        also = ("" if units in (None, unit) else
                f"; and {units_from + ' states ' + units if units_from else '--gyro-units ' + units} does not fit "
                f"either: the gyro is then in {unit}")
        raise _refusal(source, wrong_time_text(time_units, f, ts, evidence) + also)
    # Anything else is left to the note (units assumed from the magnitude): windows this long can hold a
    # field the calibration does not fit (BROAD 32's magnet without its segment), and their ratio then means
    # nothing; only a factor of 1000 within TIME_FIT is taken as the times' unit.


def _unchecked_options(units, format_units, axes_map, accel_axes, enough, m, source):
    """Refuse a gyro option that contradicts the file or the accelerometer where the data cannot settle it.

    With :data:`MIN_WINDOWS` windows the rotation checks the option (and refuses it when it disagrees);
    with fewer (a log that turns little, as PX4's sample) nothing would, and the fused heading would turn
    at 1/57 of the rate, or the other way round, with exit 0.
    """
    if enough:
        return
    why = f"the data turn too little to check it ({m} windows of {WINDOW_S} s turning {MIN_TURN_DEG:.0f}-" \
          f"{MAX_TURN_DEG:.0f} deg, {MIN_WINDOWS} needed)"
    if format_units and units in UNITS and units != format_units[0]:
        raise _refusal(source, f"--gyro-units {units}: the {format_units[1]} format stores the gyro in "
                        f"{format_units[0]}, and {why}; drop --gyro-units")
    if accel_axes:
        from .conventions import parse_axes

        if np.linalg.det(parse_axes(axes_map)) * np.linalg.det(parse_axes(accel_axes)) < 0:
            raise _refusal(source, f"--gyro-axes {axes_map} and --accel-axes {accel_axes} have opposite "
                            "handedness (one is a reflection, determinant -1): a gyro measures in right-handed "
                            f"axes like the accelerometer, so the fused heading would turn the wrong way, and "
                            f"{why}; give a --gyro-axes with the accelerometer's handedness")


#: Windows (seconds) and the turn (degrees, up to MAX_TURN_DEG) of the axes check on a log that turns
#: little (:func:`_small_turn_axes`). The PX4 sample: 8 windows of WINDOW_S turn MIN_TURN_DEG, 262 of
#: these; its gyro's right map scores 2.54 (3 is a perfect fit), the next 1.49; every other proper map of
#: its gyro is found as such. The ROS bag's field, disturbed on most rows, gives 31 against 31: undecided.
SMALL_WINDOWS_S, SMALL_TURN_DEG = (0.25, 0.5, 1.0), 3.0
#: A decided map: its score (the trace of P^T A, 3 for a perfect fit of rad/s) within SMALL_SCORE and
#: SMALL_MARGIN times the next map's.
SMALL_SCORE, SMALL_MARGIN = (2.0, 4.5), 1.4


def _small_turn_axes(t, g, static, ts: float, axes_map: str, m: int, source) -> str:
    """Check a given ``--gyro-axes`` with small turns, when too few windows turn MIN_TURN_DEG.

    The rotations over windows of SMALL_WINDOWS_S turning SMALL_TURN_DEG-MAX_TURN_DEG are fitted to the
    integrated gyro (``theta ≈ gint @ A``) and the signed permutation nearest ``A`` is taken when the fit
    decides it (SMALL_SCORE, SMALL_MARGIN). A map it contradicts is refused, as with enough windows.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    g : numpy.ndarray, shape (N, 3)
        Gyro after the map, rad/s.
    static : _StaticOrientation
    ts : float
        Median time step, seconds.
    axes_map : str
        The ``--gyro-axes`` given.
    m : int
        Windows of WINDOW_S that turn enough (fewer than MIN_WINDOWS).
    source : str or None
        The data file, for the refusal.

    Returns
    -------
    str
        The note: checked, or not checkable (naming the option).
    """
    pairs = [static_rotations(t, None, None, g, window_s=w, static=static, ts=ts, min_turn_deg=SMALL_TURN_DEG)
             for w in SMALL_WINDOWS_S]
    theta, gint = np.concatenate([p[0] for p in pairs]), np.concatenate([p[1] for p in pairs])
    unchecked = (f"gyro-axes: {axes_map} not checked: the data turn too little to tell ({m} windows of {WINDOW_S} s "
                 f"turning {MIN_TURN_DEG:.0f}-{MAX_TURN_DEG:.0f} deg, {len(theta)} of "
                 f"{SMALL_WINDOWS_S[0]}-{SMALL_WINDOWS_S[-1]} s turning {SMALL_TURN_DEG:.0f} deg or more); "
                 "make sure --gyro-axes is right")
    if len(theta) < MIN_WINDOWS:
        return unchecked
    a, *_ = np.linalg.lstsq(gint, theta, rcond=None)
    perms, traces = _perm_scores(a)
    order = np.argsort(-traces, kind="stable")
    score, second, p = float(traces[order[0]]), float(traces[order[1]]), perms[order[0]]
    if not (SMALL_SCORE[0] <= score <= SMALL_SCORE[1] and score >= SMALL_MARGIN * second):
        return unchecked
    found = axes_string(p)
    if found != "x,y,z":
        from .conventions import parse_axes

        why = ("a reflection: the gyro's frame has the other handedness" if np.linalg.det(p) < 0
               else "a rotation of the axes")
        raise _refusal(source, f"--gyro-axes {axes_map}: the gyro disagrees with the accelerometer and magnetometer: "
                       f"their rotation matches the gyro mapped by {found} ({why}, over {len(theta)} windows of "
                       f"{SMALL_WINDOWS_S[0]}-{SMALL_WINDOWS_S[-1]} s turning {SMALL_TURN_DEG:.0f} deg or more); "
                       f"pass --gyro-axes {axes_string(p @ parse_axes(axes_map))}")
    return (f"gyro-axes: {axes_map} (checked: the gyro turns as the accelerometer and magnetometer do over "
            f"{len(theta)} windows of {SMALL_WINDOWS_S[0]}-{SMALL_WINDOWS_S[-1]} s turning "
            f"{SMALL_TURN_DEG:.0f} deg or more)")


def _trapezoid_cumsum(t: np.ndarray, gyro: np.ndarray) -> np.ndarray:
    """The running trapezoidal integral of ``gyro`` (rows of 3, NaN as 0, inf as the largest float) over
    ``t`` (seconds), shape (N, 3), starting at 0; the compiled pass adds in np.cumsum's order."""
    from . import compiled

    k = compiled.kernel("ecompass_trapezoid_cumsum")
    if k is not None and gyro.ndim == 2 and gyro.shape == (len(t), 3) and len(t):
        t, g = np.ascontiguousarray(t, float), np.ascontiguousarray(gyro)
        cum = np.empty((len(t), 3))
        k(len(t), compiled.address(t), compiled.address(g), compiled.address(cum))
        return cum
    g = _finite_or_zero(gyro)
    return np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(t)[:, None], axis=0)])


def _window_means(gyro: np.ndarray, width: int) -> np.ndarray:
    """The mean of ``gyro`` (rows of 3, NaN as 0, inf as the largest float) over every window of ``width``
    rows (window j is rows j..j+width-1), component by component: shape (3, N + 1 - width). From the
    running sum, as np.cumsum adds, in one compiled pass where it is built."""
    from . import compiled

    n = len(gyro)
    k = compiled.kernel("ecompass_window_means")
    if k is not None and gyro.ndim == 2 and gyro.shape[1] == 3 and 0 < width <= n:
        g = np.ascontiguousarray(gyro, float)
        ring, out = np.empty(width + 1), np.empty((3, n + 1 - width))
        k(n, compiled.address(g), width, compiled.address(ring), compiled.address(out))
        return out
    g = _finite_or_zero(np.asarray(gyro, float))
    cum = np.concatenate([np.zeros((1, 3)), np.cumsum(g, axis=0)])
    # Component by component (contiguous rows of one axis): the same sum of squares, x then y then z.
    return np.ascontiguousarray(((cum[width:] - cum[:-width]) / width).T)


def median_step(t) -> float:
    """The median time step of ``t`` (seconds): ``float(np.median(np.diff(t)))``, 0 for fewer than 2 rows."""
    t = np.asarray(t, float)
    return median(np.diff(t), overwrite=True) if len(t) > 1 else 0.0


def _finite_or_zero(g: np.ndarray) -> np.ndarray:
    """``np.nan_to_num(g)`` (NaN to 0, inf to the largest float); ``g`` itself, not a copy, when every
    value is finite (the callers only read it)."""
    return g if np.isfinite(g).all() else np.nan_to_num(g)


def _signed_perms():
    for perm in permutations(range(3)):
        for signs in product((1.0, -1.0), repeat=3):
            p = np.zeros((3, 3))
            p[range(3), perm] = signs
            yield p


_PERMS = None


def _perm_stack() -> np.ndarray:
    """The 48 signed permutations of :func:`_signed_perms`, in its order, as one (48, 3, 3) array (made once)."""
    global _PERMS
    if _PERMS is None:
        _PERMS = np.stack(list(_signed_perms()))
    return _PERMS


def _perm_scores(a: np.ndarray):
    """The 48 signed permutations and the score of each against a fitted map ``a`` (``theta ≈ gint @ a``):
    the trace of ``P^T A`` with ``A = a.T``, 3 for a perfect fit of rad/s.

    Every entry of ``P^T A`` is one entry of ``A`` times +-1 plus two zero products, so the stacked
    product's traces are the values of one product at a time.
    """
    perms = _perm_stack()
    return perms, np.trace(np.matmul(perms.transpose(0, 2, 1), a.T), axis1=1, axis2=2)


def axes_string(p: np.ndarray) -> str:
    """A signed permutation matrix as an axis map such as ``y,x,-z`` (body = P @ file)."""
    out = []
    for i in range(3):
        j = int(np.argmax(np.abs(p[i])))
        out.append(("-" if p[i, j] < 0 else "") + "xyz"[j])
    return ",".join(out)


def _median_axis_angle(theta: np.ndarray, gint: np.ndarray) -> float:
    """Median angle (degrees) between the static rotation vectors and the integrated gyro, window by window."""
    c = np.einsum("ij,ij->i", theta, gint) / (np.linalg.norm(theta, axis=1) * np.linalg.norm(gint, axis=1))
    return float(np.degrees(median(np.arccos(np.clip(c, -1.0, 1.0)), overwrite=True)))


def _units_off(scale: float, unit: str) -> float:
    """How far (|log| of the ratio) an observed scale (radians per file unit) is from ``unit``'s."""
    return abs(np.log(scale / UNITS[unit]))


def _nearest_unit(scale: float) -> str:
    return min(UNITS, key=lambda u: _units_off(scale, u))


def _refusal(source: str | None, text: str):
    """A :class:`ecompass.errors.UserError` naming the data file first."""
    from .errors import UserError

    return UserError(f"{source}: {text}" if source else text)


def resolve_gyro(t, down, mag, gyro, units: str | None = "auto", axes_map: str = "x,y,z",
                 offset: str | float | None = "auto", source: str | None = None, units_from: str | None = None,
                 time_units: dict | None = None, format_units: tuple | None = None,
                 accel_axes: str | None = None, ts: float | None = None) -> tuple[np.ndarray, GyroConventions]:
    """Units, axes check and time offset of a body-axis gyro; returns it in rad/s.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    mag : numpy.ndarray, shape (N, 3)
        Calibrated field, body axes, Gauss.
    gyro : numpy.ndarray, shape (N, 3)
        Gyro after its axis map, in the file's units.
    units : {"auto", "rad/s", "deg/s"} or None
        Given units (``None``/``"auto"``: detect).
    axes_map : str
        The gyro axis map in use (named in messages).
    offset : "auto", "off" or float
        Gyro time offset in seconds (positive: the gyro lags), ``auto`` to
        estimate and apply when significant, ``off`` to leave the gyro as it is.
    source : str, optional
        The data file, named first in a refusal.
    units_from : str, optional
        Who stated ``units`` when the user did not (``the header ('gx [rad/s]')``), for the refusal.
    time_units : dict, optional
        How the time column's unit was decided (``Recording.info['time_units']``, from
        :func:`ecompass.io.time_units.decide`), named when the rotation shows the times are off.
    format_units : (str, str), optional
        The gyro unit the file's format defines and the format (``("rad/s", "ulog")``): ``units``
        given otherwise is refused unless the data show it.
    accel_axes : str, optional
        The accelerometer's axis map: a gyro map of the other handedness is refused unless the data
        show it (a gyro, like an accelerometer, measures in right-handed axes).
    ts : float, optional
        The median time step of ``t`` (seconds), when the caller has it already.

    Returns
    -------
    gyro_rad_s : numpy.ndarray, shape (N, 3)
        ``gyro`` itself (not a copy) when it is in rad/s and no offset is applied.
    conventions : GyroConventions
    """

    gyro = np.asarray(gyro, float)
    static = _StaticOrientation(down, mag)        # |m| and its median once, for both searches
    ts = median_step(t) if ts is None else ts     # and the time step
    theta, gint, turning = static_rotations(t, down, mag, gyro, static=static, ts=ts)
    m = len(theta)
    info = GyroConventions(units="rad/s", windows=m)
    enough = m >= MIN_WINDOWS
    if enough:
        s = median(np.linalg.norm(theta, axis=1) / np.linalg.norm(gint, axis=1), overwrite=True)
        info.scale_observed = s
    elif turning >= MIN_WINDOWS:
        # The accelerometer and magnetometer turn, the gyro reads nothing: it is not this motion's gyro.
        raise _refusal(source, f"the gyro reads zero while the accelerometer and magnetometer turn by "
                        f"{MIN_TURN_DEG:.0f}-{MAX_TURN_DEG:.0f} deg in {turning} windows of {WINDOW_S} s: the gyro "
                        "columns do not measure this motion (a logger writing zeros, another sensor's); check "
                        "them, or give --fusion off for the per-sample heading")
    else:
        # No window of WINDOW_S seconds turns enough: a short or slow recording, or times in the wrong unit
        # (200 s read as 0.2 s). Windows picked by rows tell them apart by the rotation, not the duration.
        s_rows, m_rows = rotation_scale_by_rows(t, gyro, static)
        if s_rows is not None:
            _check_by_rows(s_rows, m_rows, ts, units if units in UNITS else None, units_from, time_units, source)
    if units in (None, "auto"):
        if enough:
            best = _nearest_unit(info.scale_observed)
            info.units = best
            if _units_off(info.scale_observed, best) > np.log(3.0):
                # As for given units: a factor of 3 from both is no unit, and fusing it turns the heading wrongly.
                raise _refusal(source, f"the gyro fits neither rad/s nor deg/s: its integrated rate has to be scaled by "
                                f"{info.scale_observed:.4g} to match the accelerometer/magnetometer rotation over "
                                f"{m} windows (rad/s needs 1, deg/s {UNITS['deg/s']:.4g}): the gyro columns or "
                                "their scale are wrong (raw counts? another sensor's?); check them, or give "
                                "--fusion off for the per-sample heading")
            far = _units_off(info.scale_observed, best) > np.log(1.5)
            info.messages.append(
                f"gyro-units: detected {best} (the integrated rate times {info.scale_observed:.4g} matches the "
                f"accelerometer/magnetometer rotation over {m} windows"
                + ("; that is not close to either unit: check the gyro scale" if far else "")
                + "); override with --gyro-units rad/s|deg/s")
        else:
            p99 = float(np.nanpercentile(np.linalg.norm(gyro, axis=1), 99)) if len(gyro) else 0.0
            info.units = "deg/s" if p99 > 20.0 else "rad/s"
            info.messages.append(f"gyro-units: assumed {info.units} from the magnitude only (99th percentile "
                                 f"{p99:.3g}); the data turn too little to compare with the accelerometer and "
                                 "magnetometer; override with --gyro-units rad/s|deg/s")
    else:
        if units not in UNITS:
            raise _refusal(source, f"--gyro-units {units!r}: use rad/s or deg/s")
        info.units = units
        if enough and _units_off(info.scale_observed, units) > np.log(3.0):
            other = _nearest_unit(info.scale_observed)
            # A factor of 3 or more is never noise over MIN_WINDOWS windows; fusing it would turn the
            # heading with a wrong rate, so the disagreement is refused, not flagged.
            said = f"{units_from} states {units}, which" if units_from else f"--gyro-units {units}"
            fix = "fix the header's unit, or give" if units_from else "give"
            raise _refusal(source, f"{said} disagrees with the data: the integrated rate has to be scaled "
                            f"by {info.scale_observed:.4g} to match the accelerometer/magnetometer rotation over "
                            f"{m} windows, which fits {other}; {fix} --gyro-units {other}"
                            + ("" if units_from else " (or leave it out to detect)"))
    _unchecked_options(units, format_units, axes_map, accel_axes, enough, m, source)
    k = UNITS[info.units]
    g = gyro * k if k != 1.0 else gyro          # x * 1.0 is x: rad/s needs no new copy
    if not enough and axes_map.replace(" ", "") not in ("x,y,z", "+x,+y,+z"):
        # A map the user gave, on data that turn too little for the check below: smaller turns decide it.
        info.messages.append(_small_turn_axes(t, g, static, ts, axes_map, m, source))

    if enough:
        a, *_ = np.linalg.lstsq(gint * k, theta, rcond=None)   # theta ≈ gint @ A, A ≈ I when the axes agree
        perms, traces = _perm_scores(a)
        scores = [(float(v), p) for v, p in zip(traces, perms)]
        score, p = max(scores, key=lambda sp: sp[0])
        info.axes_found = axes_string(p)
        info.handedness_ok = bool(np.linalg.det(p) > 0)
        ident = float(np.trace(a))
        if info.axes_found != "x,y,z" and score > 2.0 and ident < 0.5 * score:
            from .conventions import parse_axes

            suggest = axes_string(p @ parse_axes(axes_map))
            why = ("a reflection: the gyro's frame has the other handedness" if not info.handedness_ok
                   else "a rotation of the axes")
            raise _refusal(source, f"--gyro-axes {axes_map}: the gyro disagrees with the accelerometer and magnetometer: "
                            f"their rotation matches the gyro mapped by {info.axes_found} ({why}, "
                            f"over {m} windows); pass --gyro-axes {suggest}")
        spread = _median_axis_angle(theta, gint)
        if spread > MAX_AXIS_ANGLE_DEG and offset not in (None, "auto", "off") and float(offset) != 0.0:
            # The rows as the given --gyro-offset moves them (the checks above do not depend on a lag of
            # a few windows; the turn of each window does).
            th, gi, _ = static_rotations(t, down, mag, shift(t, g, float(offset)), static=static, ts=ts)
            spread = _median_axis_angle(th, gi) if len(th) >= MIN_WINDOWS else spread
        if spread > MAX_AXIS_ANGLE_DEG:
            if offset == "auto":
                _refuse_shifted_rows(t, down, mag, g, static, ts, spread, m, source)
            raise _refusal(source, f"the gyro does not turn as the accelerometer and magnetometer do: over {m} "
                            f"windows the median angle between the rotation they see and the gyro's is "
                            f"{spread:.0f} deg (this recording's own gyro stays within {MAX_AXIS_ANGLE_DEG:.0f}; "
                            "BROAD's about 12): the gyro is not this recording's, or its rows are shifted against "
                            "the data (a gyro table from another log?); give this recording's gyro, or --fusion "
                            "off for the per-sample heading")
        info.messages.append(f"gyro-axes: {axes_map} (checked: the gyro turns as the accelerometer and "
                             f"magnetometer do, right-handed, over {m} windows)")

    if offset not in (None, "off"):
        if offset == "auto":
            if enough:
                tau = estimate_offset(t, down, mag, g, static=static, ts=ts)
                if tau is not None and abs(tau) > EDGE * MAX_OFFSET_S:
                    # At the search's bound: the best lag may lie beyond it (a gyro whose rows are shifted).
                    _refuse_shifted_rows(t, down, mag, g, static, ts, _median_axis_angle(theta, gint), m, source)
                info.offset_s = tau
                info.offset_applied = tau is not None and abs(tau) >= max(SIGNIFICANT_OFFSET_S, 2 * ts)
                if tau is not None:
                    info.messages.append(f"gyro time offset: {tau * 1000:+.1f} ms estimated from the rate series "
                                         + ("(applied)" if info.offset_applied else
                                            f"(below {max(SIGNIFICANT_OFFSET_S, 2 * ts) * 1000:.0f} ms: not applied)")
                                         + "; override with --gyro-offset SECONDS|off")
        else:
            info.offset_s = float(offset)
            info.offset_applied = info.offset_s != 0.0
        if info.offset_applied:
            g = shift(t, g, info.offset_s)
            info.held = held_rows(t, info.offset_s)
            held = _held_rows_message(t, info.offset_s, info.held)
            if held:
                info.messages.append(held)
    return g, info


def held_rows(t, tau: float) -> np.ndarray:
    """Rows whose time moved by ``tau`` falls before the first or after the last row's (seconds): where
    :func:`shift` holds the gyro's end reading (``tau > 0``: the last rows; ``tau < 0``: the first).

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds, in time order.
    tau : float
        The applied offset, seconds (positive: the gyro lags).

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
    """
    t = np.asarray(t, float)
    if len(t) == 0 or not np.isfinite(tau) or tau == 0.0:
        return np.zeros(len(t), bool)
    return t + tau > t[-1] if tau > 0 else t + tau < t[0]


def _held_rows_message(t, tau: float, out=None) -> str:
    """The note on the rows that a time offset moves past the gyro table's end, or "" if there are none.

    :func:`shift` holds the gyro's first (``tau < 0``) or last (``tau > 0``) reading over them: a held rate
    is right only while the sensor turns steadily, so the heading there is not the fused one; the note names
    the span (seconds from the first row) so that the user can trim it.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    tau : float
        The applied offset, seconds (positive: the gyro lags).
    out : numpy.ndarray of bool, shape (N,), optional
        :func:`held_rows` of ``t`` and ``tau``, when the caller has it.
    """
    t = np.asarray(t, float)
    out = held_rows(t, tau) if out is None else out       # none for no rows, no offset or a NaN one
    k = int(np.count_nonzero(out))
    if k == 0:
        return ""
    span = t[out] - t[0]
    end = "last" if tau > 0 else "first"
    rows, fall = (f"{k} rows", "fall") if k > 1 else ("row", "falls")
    return (f"gyro time offset {tau:+.3f} s: the {end} {rows} ({span.min():.1f}-{span.max():.1f} s) {fall} past "
            f"the gyro table's {end} reading, which is held there; the fused heading in that span is right only "
            "while the sensor is still or turns steadily (heading_flags marks those rows; trim them to leave "
            "them out)")


#: An estimated offset beyond this fraction of MAX_OFFSET_S is at the search's bound.
EDGE = 0.9


def _refuse_shifted_rows(t, down, mag, g, static, ts: float, spread: float, m: int, source):
    """Refuse a gyro whose rows are shifted against the data by more than MAX_OFFSET_S, when the data show it.

    The lag is searched up to WIDE_OFFSET_S (:func:`estimate_offset`) and taken as found only when the
    gyro moved by it turns as the accelerometer and magnetometer do (the median axis angle, see
    WIDE_OFFSET_S). Returns (nothing) when no such lag is found: the caller goes on as before.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down, mag : numpy.ndarray, shape (N, 3)
        Gravity direction (g) and field (Gauss), body axes.
    g : numpy.ndarray, shape (N, 3)
        Gyro, rad/s, body axes.
    static : _StaticOrientation
    ts : float
        Median time step, seconds.
    spread : float
        Median axis angle of the rows as they are, degrees.
    m : int
        Windows behind ``spread``.
    source : str or None
        The data file, for the refusal.
    """
    tau = estimate_offset(t, down, mag, g, max_offset_s=WIDE_OFFSET_S, static=static, ts=ts)
    if tau is None or abs(tau) <= MAX_OFFSET_S + ts:
        return
    theta, gint, _ = static_rotations(t, down, mag, shift(t, g, tau), static=static, ts=ts)
    if len(theta) < MIN_WINDOWS:
        return
    moved = _median_axis_angle(theta, gint)
    if moved > MAX_AXIS_ANGLE_DEG or moved > LAG_GAIN * spread:
        return
    raise _refusal(source, f"the gyro's rows {'lag' if tau > 0 else 'lead'} the data's by {abs(tau):.3f} s: "
                   "moved by that, the gyro turns as the accelerometer and magnetometer do (median axis angle "
                   f"{moved:.0f} deg, {spread:.0f} deg as they are, over {m} windows; the automatic "
                   f"--gyro-offset covers +-{MAX_OFFSET_S} s): the gyro table is not on the data's clock "
                   "(another logger's start?); give a gyro table with the data's rows"
                   + (f", or --gyro-offset {tau:.3f} (its first or last {abs(tau):.1f} s then hold the gyro's end "
                      "reading)" if abs(tau) <= GIVEN_OFFSET_MAX_S else ""))


def shift(t, x, tau):
    """``x`` resampled at ``t + tau`` (seconds), by linear interpolation, ends held."""
    return np.stack([np.interp(np.asarray(t) + tau, t, x[:, j]) for j in range(x.shape[1])], axis=1)


def estimate_offset(t, down, mag, gyro_rad_s, max_offset_s: float = MAX_OFFSET_S, static=None,
                    ts: float | None = None) -> float | None:
    """Gyro time offset (seconds, positive: the gyro lags) that best aligns it with the static rotation rate.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down, mag : numpy.ndarray, shape (N, 3)
        Gravity direction (g) and calibrated field (Gauss), body axes.
    gyro_rad_s : numpy.ndarray, shape (N, 3)
        Body rates, rad/s.
    max_offset_s : float
        Largest offset searched, seconds.
    static : _StaticOrientation, optional
        The static orientation of ``down`` and ``mag``, when the caller has it already.
    ts : float, optional
        The median time step of ``t`` (seconds), when the caller has it already.

    Returns
    -------
    float or None
        None when the data do not turn enough to tell.
    """
    t = np.asarray(t, float)
    ts = median_step(t) if ts is None else ts
    h = max(1, int(round(0.5 * OFFSET_WINDOW_S / ts)))
    n = len(t)
    c = np.arange(h, n - h)
    # Evenly thinned centres (a few thousand windows settle a lag to a fraction of a sample), and the
    # static orientation only at their ends.
    c = c[::max(1, len(c) // MAX_OFFSET_WINDOWS)]
    static = _StaticOrientation(down, mag) if static is None else static
    r_lo, ok_lo = static.at(c - h)
    r_hi, ok_hi = static.at(c + h)
    good = ok_lo & ok_hi
    c, r_lo, r_hi = c[good], r_lo[good], r_hi[good]
    w_obs = relative_rotvec(r_lo, r_hi) / (t[c + h] - t[c - h])[:, None]
    speed = np.linalg.norm(w_obs, axis=1)
    sel = speed > np.radians(5.0)
    if sel.sum() < MIN_OFFSET_WINDOWS:
        return None
    c, w_obs = c[sel], w_obs[sel]
    # The static rate at c is a mean over [c-h, c+h]: compare with the same mean of the gyro, over
    # every window of 2h+1 rows, once (window j is rows j..j+2h); each lag then only picks rows of it.
    width = 2 * h + 1
    mean_cols = _window_means(np.asarray(gyro_rad_s), width)
    w_cols = np.ascontiguousarray(w_obs.T)
    first = c - h
    kmax = int(round(max_offset_s / ts))
    costs = {}
    from . import compiled

    # The squared differences in one C pass where it is built (numpy's element steps, in their order).
    k_sq = compiled.kernel("ecompass_lag_squares")
    first64 = np.ascontiguousarray(first, np.int64)

    def evaluate(lags):
        """The cost of each lag not yet known, the lags taken together (each its own numbers)."""
        todo = np.array([L for L in dict.fromkeys(lags) if L not in costs], np.int64)
        if not len(todo):
            return
        # The windows that stay inside the recording at each lag: first is increasing, so they are the
        # run with 0 <= first + L and first + L + width <= n.
        i0s = np.searchsorted(first, -todo, side="left")
        i1s = np.searchsorted(first, n - width - todo, side="right")
        out = (np.abs(todo) > kmax) | (i1s - i0s < 0.5 * len(c))
        for L in todo[out]:
            costs[int(L)] = np.inf
        lags_in, i0s, i1s = todo[~out], i0s[~out], i1s[~out]
        if not len(lags_in):
            return
        # Each lag's rows, clipped into the windows' range where it leaves them (those are not averaged).
        if k_sq is not None:
            s = np.empty((len(lags_in), len(first)))
            a = compiled.address
            k_sq(len(lags_in), a(lags_in), len(first), a(first64), mean_cols.shape[1], a(mean_cols), a(w_cols), a(s))
        else:
            d = np.take(mean_cols, np.clip(first[None, :] + lags_in[:, None], 0, mean_cols.shape[1] - 1), axis=1)
            d -= w_cols[:, None, :]
            d *= d
            s = d[0] + d[1] + d[2]
        # The lags whose windows are the same run share one mean along rows (each row's sum is the 1-D
        # mean's: the same pairwise sum over a contiguous row).
        spans = i0s * (len(first) + 1) + i1s
        for key in np.unique(spans):
            rows = np.flatnonzero(spans == key)
            i0, i1 = int(i0s[rows[0]]), int(i1s[rows[0]])
            for L, v in zip(lags_in[rows], np.mean(s[rows, i0:i1], axis=1)):
                costs[int(L)] = float(v)

    def cost(L):
        if L not in costs:
            evaluate([L])
        return costs[L]

    # The cost is smooth over lags much shorter than the 2h+1 window: a coarse grid, then every lag
    # around its best point.
    step = max(1, h // 4)
    coarse = range(-kmax, kmax + 1, step)
    # In blocks of lags: a wide search's lags times windows would not fit in memory at once (each lag's
    # cost is its own numbers, whatever block it is in).
    for i in range(0, len(coarse), 512):
        evaluate(coarse[i:i + 512])
    best = min(coarse, key=cost)
    fine = range(best - step, best + step + 1)
    evaluate(list(fine) + [best - step - 1, best + step + 1])
    best = min(fine, key=cost)
    if not np.isfinite(cost(best)):
        return None
    frac = 0.0
    lo, mid, hi = cost(best - 1), cost(best), cost(best + 1)
    if np.isfinite(lo) and np.isfinite(hi):
        den = lo - 2 * mid + hi
        frac = 0.5 * (lo - hi) / den if den > 0 else 0.0
    return float((best + frac) * ts)
