"""The one data structure every reader returns."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ImuStream:
    """The accelerometer (and gyro) at their own, full rate, before alignment.

    Log formats carry the IMU faster than the magnetometer (a PX4 log: about
    250 Hz against 100 Hz). ``Recording.accel``/``gyro`` are interpolated
    onto the magnetometer times; this keeps the original samples, so a
    fusion filter can run at the IMU rate.

    Attributes
    ----------
    t : numpy.ndarray, shape (K,)
        Time, seconds, on the same origin as the owning ``Recording.t``
        (so it may start below 0 when the IMU starts before the first kept
        magnetometer sample). Strictly increasing, finite.
    accel : numpy.ndarray, shape (K, 3)
        Accelerometer in the file's axes and units (``conventions['accel_units']``).
    gyro : numpy.ndarray, shape (K, 3) or None
        Gyroscope in the file's axes, ``conventions['gyro_units']`` (rad/s
        for every log format).
    """

    t: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray | None = None

    def __post_init__(self):
        self.t = np.asarray(self.t, float).reshape(-1)
        self.accel = np.asarray(self.accel, float).reshape(-1, 3)
        if self.gyro is not None:
            self.gyro = np.asarray(self.gyro, float).reshape(-1, 3)
        n = len(self.t)
        assert self.accel.shape[0] == n and (self.gyro is None or self.gyro.shape[0] == n), \
            "reader returned a ragged IMU stream"

    def __len__(self) -> int:
        return len(self.t)

    def between(self, t0: float, t1: float) -> "ImuStream":
        """Samples with ``t0 <= t <= t1`` (seconds, the stream's origin)."""
        k = (self.t >= t0) & (self.t <= t1)
        return ImuStream(self.t[k], self.accel[k], None if self.gyro is None else self.gyro[k])


@dataclass
class Recording:
    """Raw samples from one file, in the file's own axes and units.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Time, seconds since the first sample (``arange(N)`` when the file has none).
    accel : numpy.ndarray, shape (N, 3)
        Accelerometer in ``conventions['accel_units']``.
    mag : numpy.ndarray, shape (N, 3)
        Magnetometer in ``conventions['mag_units']``.
    gyro : numpy.ndarray, shape (N, 3) or None
        Gyroscope in ``conventions['gyro_units']`` when the format defines
        them (rad/s for the log formats and MotionCal), else in the file's
        units (tables: not known, to be detected).
    source : str
        Path the data came from (used in messages).
    format : str
        ``csv``, ``npy``, ``parquet``, ``ulog``, ``dataflash``, ``rosbag``, ``motioncal`` ...
    conventions : dict
        Conventions the *format* defines (for example a ULog is specific force
        and Gauss). Keys as in :class:`ecompass.conventions.Conventions`,
        plus ``gyro_units`` (``"rad/s"``); missing keys are unknown and get
        detected or taken from options.
    info : dict
        Reader notes for ``inspect``: topics or messages used, rates, counts of
        dropped samples, and free-text ``notes``.
    has_time : bool
        Whether ``t`` came from the file.
    imu : ImuStream or None
        The IMU at its own rate, before alignment onto ``t`` (log readers);
        None for tables, where every row holds all sensors.
    """

    t: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    gyro: np.ndarray | None = None
    source: str = ""
    format: str = ""
    conventions: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)
    has_time: bool = True
    imu: ImuStream | None = None

    def __post_init__(self):
        self.t = np.asarray(self.t, float).reshape(-1)
        self.accel = np.asarray(self.accel, float).reshape(-1, 3)
        self.mag = np.asarray(self.mag, float).reshape(-1, 3)
        if self.gyro is not None:
            self.gyro = np.asarray(self.gyro, float).reshape(-1, 3)
        n = len(self.t)
        assert self.accel.shape[0] == n and self.mag.shape[0] == n, "reader returned ragged arrays"
        assert self.gyro is None or self.gyro.shape[0] == n, "reader returned ragged arrays"

    def __len__(self) -> int:
        return len(self.t)

    def subset(self, idx) -> "Recording":
        """Rows ``idx`` (a slice, boolean mask or index array) as a new Recording.

        ``imu`` is kept whole: it is on its own time base, and the kept rows
        need not be contiguous (use :meth:`ImuStream.between` to crop it).
        """
        return Recording(self.t[idx], self.accel[idx], self.mag[idx],
                         None if self.gyro is None else self.gyro[idx],
                         self.source, self.format, dict(self.conventions), dict(self.info),
                         self.has_time, self.imu)


def _finite_steps(t: np.ndarray):
    """Indices of the finite times and the steps between them, or None for fewer than two."""
    t = np.asarray(t, float)
    idx = np.flatnonzero(np.isfinite(t))
    return None if idx.size < 2 else (idx, np.diff(t[idx]))


def time_step_back(t: np.ndarray) -> int | None:
    """Index of the first sample whose time is earlier than the one before it (NaN times skipped), or None.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times, seconds.
    """
    steps = _finite_steps(t)
    if steps is None:
        return None
    idx, d = steps
    back = np.flatnonzero(d < 0)
    return int(idx[back[0] + 1]) if back.size else None


def time_repeats(t: np.ndarray) -> tuple[int, int | None]:
    """Rows whose time equals the row before (NaN times skipped): their count, and the first one's index.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times, seconds.
    """
    steps = _finite_steps(t)
    if steps is None:
        return 0, None
    idx, d = steps
    same = np.flatnonzero(d == 0)
    return int(same.size), (int(idx[same[0] + 1]) if same.size else None)


#: A step between two rows longer than this many median steps is a gap (dropped rows): the filter, which
#: steps by the median interval, is bridged across it up to ``ecompass.fusion.BRIDGE_MAX_S`` (stepped on
#: at its own rate with the gyro interpolated, the gap's rotation integrated) and restarts after a longer
#: one. Bridging is not stepping over. On BROAD 01 with 0.1, 0.5 or 2 s cut out at 50, 100 and
#: 150 s, stepping over the gaps gave 1.9, 5.9 and 6.1 deg heading RMS over the movement (offline; online
#: 2.3, 9.4, 3.8) and restarting 1.2 (online 1.4-1.6), the uncut recording 1.2 (online 1.1).
GAP_STEPS = 5.0


@dataclass(frozen=True)
class TimeGaps:
    """The gaps in a time column (:func:`gaps`): the ones said in the time note, and the filter's restarts.

    Attributes
    ----------
    count : int
        Steps longer than the note's bar (``factor`` median steps and ``min_s`` seconds).
    at : int or None
        The row after the longest of them.
    longest : float
        Its length, seconds (0 without one).
    restarts : numpy.ndarray of int
        Rows that follow a step longer than :data:`GAP_STEPS` times ``ts`` (empty without ``ts``).
    """
    count: int
    at: int | None
    longest: float
    restarts: np.ndarray


def gaps(t: np.ndarray, ts: float | None = None, factor: float = 50.0, min_s: float = 1.0) -> TimeGaps:
    """The gaps in ``t``, from one pass over its steps: those the time note says and the filter's restarts.

    A note gap is a step longer than ``factor`` median steps and ``min_s`` seconds; the median step is
    taken over an evenly thinned tenth of the steps at most 10^4 (a gap's bar need not be exact), and a
    step next to a NaN time is no gap. A restart follows every step longer than :data:`GAP_STEPS` times
    ``ts``, the filter's own step (:func:`ecompass.fusion.sample_time`).

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times, seconds.
    ts : float, optional
        The filter's time step, seconds; without it there are no restarts.
    factor : float
        Median steps a note gap is longer than.
    min_s : float
        Seconds a note gap is longer than.
    """
    t = np.asarray(t, float)
    none = np.zeros(0, np.intp)
    if len(t) < 2:
        return TimeGaps(0, None, 0.0, none)
    d = np.diff(t)
    restarts = np.flatnonzero(d > GAP_STEPS * ts) + 1 if ts is not None and ts > 0 else none
    sample = d[::max(1, len(d) // 10000)]
    pos = sample[sample > 0]
    if not pos.size:
        return TimeGaps(0, None, 0.0, restarts)
    bar = max(factor * float(np.median(pos)), min_s)
    if ts is not None and ts > 0 and bar >= GAP_STEPS * ts:
        # The note's gaps are among the restarts: look only at those steps (a pass over all saved).
        cand = restarts - 1
        big = cand[d[cand] > bar]
    else:
        with np.errstate(invalid="ignore"):
            big = np.flatnonzero(d > bar)
    if not big.size:
        return TimeGaps(0, None, 0.0, restarts)
    k = int(big[np.argmax(d[big])])            # the first of the longest, as argmax over all steps
    return TimeGaps(int(big.size), k + 1, float(d[k]), restarts)


def time_gaps(t: np.ndarray, factor: float = 50.0, min_s: float = 1.0) -> tuple[int, int | None, float]:
    """The time note's gaps of :func:`gaps`: their count, the longest one's row after it and its length, s.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Sample times, seconds.
    factor : float
        Median steps a gap is longer than.
    min_s : float
        Seconds a gap is longer than.
    """
    g = gaps(t, None, factor, min_s)
    return g.count, g.at, g.longest
