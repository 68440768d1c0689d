"""Does the calibration make the field agree with the gyro? Apply it only where it does.

A calibration is fitted to make ``|m|`` constant and the dip angle steady.
Both can improve while the *heading* gets worse: on BROAD trial 01 (a
factory-calibrated magnetometer, an indoor field whose strength changes by
a few percent from place to place) the full soft-iron model lowers the
held-out ``|m|`` spread from 3.5 % to 2.8 % (fitted on one half of the
recording, scored on the other) and turns the field's direction by 2-3 deg
(median 2.4), differently in each orientation: the fused heading error grows
from 3.35 to 5.3 deg.

The gyro is a witness the fit never saw. Rotated into the earth frame by
the gyro and accelerometer alone (VQF's 6-D orientation), a correctly
calibrated field keeps its horizontal direction while the sensor turns; a
wrong calibration makes it swing with the orientation. Over windows short
enough for the 6-D heading drift to stay far below a degree
(:data:`WINDOW_S`), the RMS of the field's earth-frame azimuth about its
window mean measures exactly the heading error a calibration causes or
removes. Each calibrated time span (the whole recording, or each
distortion segment) gets its calibration only when that scatter is clearly
lower with it than with the field as recorded (:data:`MIN_IMPROVEMENT`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import quaternion as quat
from .conventions import STANDARD_GRAVITY
from .median import median
from .rows import row_finite

#: Window of the azimuth mean, seconds: many orientations inside, little 6-D heading drift.
WINDOW_S = 10.0
#: The calibration is applied in a span when it lowers the azimuth scatter to below this fraction of
#: the scatter of the field as recorded (ties and noise keep the recorded field: "none" is the simpler model).
MIN_IMPROVEMENT = 0.95
#: Rate (Hz) the gyro + accelerometer orientation of the check runs at (block means above it).
CHECK_RATE_HZ = 50.0
#: Rows per block of the row-by-row steps (their temporaries stay in cache).
BLOCK_ROWS = 8192
#: Spans with fewer usable rows than this are not judged (the calibration is kept there).
MIN_ROWS = 200
CHOICES = ("auto", "always")


@dataclass
class SpanVerdict:
    """The check of one calibrated span: azimuth scatter (degrees RMS) with and without the calibration."""

    t_start: float
    t_end: float
    rows: int
    scatter_cal_deg: float
    scatter_raw_deg: float
    applied: bool
    label: str = ""


@dataclass
class GyroCheck:
    """What :func:`check_calibration_with_gyro` decided.

    Attributes
    ----------
    mag : numpy.ndarray, shape (N, 3)
        The field to fuse, Gauss: calibrated where the calibration was kept, as recorded elsewhere.
    usable : numpy.ndarray of bool, shape (N,)
    spans : list of SpanVerdict
    messages : list of str
    """

    mag: np.ndarray
    usable: np.ndarray
    spans: list = field(default_factory=list)
    messages: list = field(default_factory=list)

    @property
    def applied_anywhere(self) -> bool:
        return any(s.applied for s in self.spans)


def gyro_orientation(t, down, gyro, imu=None, ts: float | None = None) -> np.ndarray:
    """VQF's 6-D (gyro + accelerometer) orientation at the rows ``t``, ENU, scalar first.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    gyro : numpy.ndarray, shape (N, 3)
        Body rates, rad/s (ignored when ``imu`` is given).
    imu : tuple (t_imu, down_imu, gyro_imu), optional
        The IMU at its own rate (seconds, g, rad/s); the result is interpolated onto ``t``.
    ts : float, optional
        ``fusion.sample_time(t)`` (seconds), when the caller has it (not used with ``imu``).
    """
    import vqf

    from . import compiled
    from .fusion import sample_time

    tf, df, gf = (t, down, gyro) if imu is None else imu
    tf = np.asarray(tf, float)
    ts = sample_time(tf, "the IMU stream") if ts is None or imu is not None else ts
    # Only the heading change over WINDOW_S matters here: the causal filter (a quarter of the offline
    # filter's time) on block means of CHECK_RATE_HZ is enough; a block mean of the rate integrates to
    # the same rotation, and the accelerometer only steadies the tilt.
    k = max(1, int(1.0 / (ts * CHECK_RATE_HZ)))
    m = len(tf) // k
    k_mean = compiled.kernel("ecompass_block_means")
    rows3 = all(np.shape(x) == (len(tf), 3) for x in (df, gf))
    if k > 1 and m >= 10 and k_mean is not None and rows3:
        # Scaled, zeroed where not finite and averaged in one C pass: the bits of the steps below.
        g, acc = np.empty((m, 3)), np.empty((m, 3))
        for x, scale, out in ((gf, 1.0, g), (df, -STANDARD_GRAVITY, acc)):
            x = np.ascontiguousarray(x, float)
            k_mean(m, k, compiled.address(x), scale, compiled.address(out))
        tq = tf[:m * k].reshape(m, k).mean(axis=1)
    else:
        acc = np.array(df, float) * -STANDARD_GRAVITY
        acc[~row_finite(acc)] = 0.0
        g = np.array(gf, float)
        g[~row_finite(g)] = 0.0
        if k > 1 and m >= 10:
            g, acc = _block_mean(g, k, m), _block_mean(acc, k, m)
            tq = tf[:m * k].reshape(m, k).mean(axis=1)
        else:
            k, tq = 1, tf
    q = vqf.VQF(ts * k).updateBatch(np.ascontiguousarray(g), np.ascontiguousarray(acc))["quat6D"]
    q = quat.normalise(np.asarray(q, float))
    return q if (k == 1 and imu is None) else quat.interpolate(tq, q, np.asarray(t, float))


def _block_mean(x: np.ndarray, k: int, m: int) -> np.ndarray:
    """Means of ``m`` consecutive blocks of ``k`` rows: the bits of ``x[:m * k].reshape(m, k, 3).mean(axis=1)``
    (that reduction adds the k rows in order, as here), in k passes over whole columns instead."""
    s = x[0:m * k:k].copy()
    for i in range(1, k):
        s += x[i:m * k:k]
    s /= k
    return s


def horizontal_rows(q6: np.ndarray) -> tuple:
    """The first two rows of the rotation matrices of ``q6`` (body to ENU): ``(r00, r01, r02, r10, r11, r12)``.

    Parameters
    ----------
    q6 : numpy.ndarray, shape (N, 4)
        Body-to-earth orientation (ENU), scalar first.
    """
    w, a, b, c = q6[:, 0], q6[:, 1], q6[:, 2], q6[:, 3]
    return (1 - 2 * (b * b + c * c), 2 * (a * b - w * c), 2 * (a * c + w * b),
            2 * (a * b + w * c), 1 - 2 * (a * a + c * c), 2 * (b * c - w * a))


def azimuth_residual_deg(q6: np.ndarray, mag: np.ndarray, valid: np.ndarray, window: int,
                         rows: tuple | None = None) -> np.ndarray:
    """Earth-frame azimuth of the field about its moving mean, degrees (NaN where not valid).

    Parameters
    ----------
    q6 : numpy.ndarray, shape (N, 4)
        Body-to-earth orientation (ENU) from the gyro and accelerometer.
    mag : numpy.ndarray, shape (N, 3)
        Field, body axes, any unit.
    valid : numpy.ndarray of bool, shape (N,)
    window : int
        Rows in the moving mean.
    rows : tuple, optional
        :func:`horizontal_rows` of ``q6``, when the caller has them (several fields on one orientation).
    """
    from scipy.ndimage import uniform_filter1d

    from . import compiled

    mag, valid = np.asarray(mag, float), np.asarray(valid, bool)
    k_dir, k_arg = compiled.kernel("ecompass_azimuth_directions"), compiled.kernel("ecompass_azimuth_arguments")
    if k_dir is not None and k_arg is not None and mag.ndim == 2 and mag.shape[1] == 3:
        # The same row steps in the same order in two C passes (horizontal_rows from q6 inside):
        # the same numbers, NaN where the numpy steps give NaN.
        q, m, v = (np.ascontiguousarray(x) for x in (np.asarray(q6, float), mag, valid))
        n = len(m)
        cx, cy, y, x = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        ok = np.empty(n, bool)
        a = compiled.address
        if n:
            k_dir(n, a(q), a(m), a(v), a(cx), a(cy), a(ok))
        mx, my = uniform_filter1d(cx, window, mode="nearest"), uniform_filter1d(cy, window, mode="nearest")
        if n:
            k_arg(n, a(cx), a(cy), a(mx), a(my), a(ok), a(y), a(x))
        return np.degrees(np.arctan2(y, x, out=y), out=y)
    r00, r01, r02, r10, r11, r12 = horizontal_rows(q6) if rows is None else rows
    n = len(mag)
    cx, cy, r = np.empty(n), np.empty(n), np.empty(n)
    ok = np.empty(n, bool)
    # Block by block (every step but the moving mean is row by row: the whole arrays' bits), so that
    # the temporaries stay in cache.
    for i in range(0, n, BLOCK_ROWS):
        s = slice(i, i + BLOCK_ROWS)
        m = np.where(valid[s, None], mag[s], 0.0)
        # The horizontal (first two) earth components of R(q) m, closed form.
        ex = r00[s] * m[:, 0] + r01[s] * m[:, 1] + r02[s] * m[:, 2]
        ey = r10[s] * m[:, 0] + r11[s] * m[:, 1] + r12[s] * m[:, 2]
        h = np.hypot(ex, ey)
        ok[s] = valid[s] & (h > 0) & np.isfinite(h)
        with np.errstate(invalid="ignore", divide="ignore"):
            cx[s], cy[s] = np.where(ok[s], ex / h, 0.0), np.where(ok[s], ey / h, 0.0)
    # Rows left out add zero: they do not move the mean direction.
    mx, my = uniform_filter1d(cx, window, mode="nearest"), uniform_filter1d(cy, window, mode="nearest")
    for i in range(0, n, BLOCK_ROWS):
        s = slice(i, i + BLOCK_ROWS)
        a, b, u, v = cx[s], cy[s], mx[s], my[s]
        ang = np.degrees(np.arctan2(b * u - a * v, a * u + b * v))    # angle of z * conj(mean)
        r[s] = np.where(ok[s] & ((u != 0) | (v != 0)), ang, np.nan)
    return r


def _identity(cal: np.ndarray, raw: np.ndarray, inside: np.ndarray) -> bool:
    """``np.allclose(cal[inside], raw[inside], rtol=0, atol=1e-12)``, first on a few of those rows: a
    calibration that changes the field shows it there at once, and the whole comparison (and its copies
    of the rows) is left for one that may not."""
    first = np.flatnonzero(inside[:4096])[:64]
    if not np.allclose(cal[first], raw[first], rtol=0, atol=1e-12):
        return False
    return bool(np.allclose(cal[inside], raw[inside], rtol=0, atol=1e-12))


def _rms(x, inside):
    """RMS of the finite values of ``x`` at the rows ``inside`` (one selection, in row order)."""
    x = x[inside & np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else float("nan")


def check_calibration_with_gyro(t, q6, raw, cal_mag, usable, spans=None, window_s: float = WINDOW_S,
                                mode: str = "auto", ts: float | None = None, raw_finite=None) -> GyroCheck:
    """Keep the calibration in each span only where it makes the field agree better with the gyro.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    q6 : numpy.ndarray, shape (N, 4)
        Gyro + accelerometer orientation (:func:`gyro_orientation`).
    raw : numpy.ndarray, shape (N, 3)
        The field as recorded (normalised axes and units), Gauss.
    cal_mag : numpy.ndarray, shape (N, 3)
        The calibrated field (per segment), Gauss.
    usable : numpy.ndarray of bool, shape (N,)
        Rows of ``cal_mag`` with a calibration.
    spans : list of (t_start, t_end, label), optional
        The calibrated spans (default: the whole recording).
    window_s : float
        Seconds.
    mode : {"auto", "always"}
        ``always`` measures and reports but keeps the calibration everywhere.
    ts : float, optional
        The median time step of ``t`` (seconds), when the caller has it.
    raw_finite : numpy.ndarray of bool, shape (N,), optional
        ``row_finite(raw)``, when the caller has it.

    Returns
    -------
    GyroCheck
    """
    t = np.asarray(t, float)
    n = len(t)
    if ts is None:
        ts = median(np.diff(t), overwrite=True) if n > 1 else 1.0
    window = max(3, int(round(window_s / ts)))
    finite = row_finite(raw) if raw_finite is None else raw_finite
    from . import compiled

    # The compiled residual takes q6 itself; the numpy one shares the rotation rows of both fields.
    rows = None if compiled.kernel("ecompass_azimuth_directions") is not None else horizontal_rows(q6)
    r_cal = azimuth_residual_deg(q6, cal_mag, usable, window, rows)
    r_raw = azimuth_residual_deg(q6, raw, finite, window, rows)
    if not spans:
        spans = [(float(t[0]), float(t[-1]), "the whole recording")] if n else []
    mag, use = np.array(cal_mag, float), np.array(usable, bool)
    out = GyroCheck(mag, use)
    raw = np.asarray(raw, float)
    for a, b, label in spans:
        inside = (t >= a) & (t <= b) & usable
        k = int(inside.sum())
        if k and _identity(cal_mag, raw, inside):
            continue            # an identity calibration (model none): nothing to decide
        sc, sr = _rms(r_cal, inside), _rms(r_raw, inside)
        judged = k >= MIN_ROWS and np.isfinite(sc) and np.isfinite(sr)
        keep = mode == "always" or not judged or sc < MIN_IMPROVEMENT * sr
        out.spans.append(SpanVerdict(a, b, k, sc, sr, keep, label))
        if not keep:
            # mag[inside] = raw[inside], without gathering the rows first.
            np.copyto(mag, raw, where=inside[:, None])
    for s in out.spans:
        if not np.isfinite(s.scatter_cal_deg) or s.rows < MIN_ROWS:
            continue
        what = (f"calibration on {s.label} ({s.t_start:.1f}-{s.t_end:.1f} s): the field's earth-frame direction, "
                f"held against the gyro's rotation, scatters {s.scatter_cal_deg:.2f} deg RMS with it and "
                f"{s.scatter_raw_deg:.2f} deg as recorded ({window_s:.0f} s windows)")
        if s.applied and mode == "always" and not s.scatter_cal_deg < MIN_IMPROVEMENT * s.scatter_raw_deg:
            out.messages.append(what + ": applied (--apply-cal always) although it does not agree better")
        elif s.applied:
            out.messages.append(what + ": applied")
        else:
            out.messages.append(what + ": NOT applied, the field as recorded is used there (the calibration does "
                                       f"not lower the scatter below {100 * MIN_IMPROVEMENT:.0f} % of the "
                                       "recorded field's: it fits something other than the sensor's distortion, "
                                       "or the sensor is already calibrated); --apply-cal always applies it")
    return out
