"""The incremental engine: a thinned buffer refitted in the background with calibrate's own code.

Each refit takes the kept samples, normalises them with the session's
convention flags (:func:`ecompass.normalise.normalise`, detection included)
and fits them with :func:`ecompass.pipeline.calibrate` — the same fit and
quality report as ``ecompass calibrate``. On top of the quality report it
computes MotionCal's numbers, the motion still needed, and the progress to
the chosen level.

Levels, by the expected heading error from the calibration (parameter
uncertainty at 30 deg tilt, :mod:`ecompass.quality`), on a calibration that
``calibrate`` would write:

- ``good``: at most :data:`LEVELS` ``["good"]`` = 2 deg;
- ``excellent``: at most 0.5 deg;

both with at least :data:`MIN_KEPT` samples kept on the sphere (with fewer,
the uncertainty estimate is itself too uncertain to stop on).
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

import numpy as np

from .. import pipeline
from ..apply import apply_calibration
from ..conventions import TO_GAUSS, MagUnits, parse_axes
from ..errors import UserError
from ..fit import CalibrationRefused
from ..normalise import normalise
from ..recording import Recording
from . import guidance
from .motioncal import motioncal_numbers
from .thinning import DEFAULT_CAPACITY, ThinnedBuffer

#: Expected heading error (deg, at 30 deg tilt, from the parameter uncertainty) of each level.
LEVELS = {"good": 2.0, "excellent": 0.5}
#: Kept samples below which no level counts as reached.
MIN_KEPT = 100
#: Seconds between refits (at least; a refit that takes longer stretches it so one core is never used up).
REFIT_INTERVAL_S = 0.5


@dataclass
class Status:
    """One refit's numbers (a snapshot the views read; never modified after it is published).

    Attributes
    ----------
    refit : int
        Number of this refit (0 = none yet).
    kept : int
        Samples in the buffer at the refit.
    fit_seconds : float
        Time the refit took, s.
    run : ecompass.pipeline.CalibrationRun or None
        The calibration, when not refused.
    refused : list of str
        Why ``calibrate`` would refuse these samples (empty when it would not).
    heading_error_deg : float
        Expected heading error at 30 deg tilt, degrees (NaN before a calibration).
    motioncal : dict
        Gaps, variance, wobble, fit error (percent), ``passes``.
    occupied : numpy.ndarray of bool, shape (100,)
        Equal-area regions holding a sample.
    motions : list of dict
        The motion still needed, largest group first.
    level : str or None
        Highest level reached.
    progress : float
        0..1 towards the chosen level.
    points : numpy.ndarray, shape (N, 3)
        Calibrated field of the kept samples, Gauss (raw minus centre before a calibration).
    raw : numpy.ndarray, shape (N, 3)
        The kept samples normalised (body axes, Gauss) but not calibrated.
    sphere : tuple
        ``(offset, matrix, field strength)`` of the calibration (centre, identity and median radius before one).
    messages : list of str
        Convention notes (what was detected, why, and the flag that overrides it).
    """

    refit: int = 0
    kept: int = 0
    fit_seconds: float = float("nan")
    run: object = None
    refused: list = field(default_factory=list)
    heading_error_deg: float = float("nan")
    heading_error_level_deg: float = float("nan")
    motioncal: dict = field(default_factory=dict)
    occupied: np.ndarray = field(default_factory=lambda: np.zeros(100, bool))
    motions: list = field(default_factory=list)
    level: str | None = None
    progress: float = 0.0
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    messages: list = field(default_factory=list)
    time: float = 0.0
    raw: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    sphere: tuple = (np.zeros(3), np.eye(3), float("nan"))

    @property
    def calibration(self):
        return None if self.run is None else self.run.calibration

    def reached(self, level: str) -> bool:
        return self.run is not None and self.kept >= MIN_KEPT and self.heading_error_deg <= LEVELS[level]


def level_of(e30: float, kept: int = MIN_KEPT) -> str | None:
    """Highest level an expected heading error (deg) reaches with ``kept`` samples."""
    if kept < MIN_KEPT:
        return None
    best = None
    for name, lim in sorted(LEVELS.items(), key=lambda kv: -kv[1]):
        if np.isfinite(e30) and e30 <= lim:
            best = name
    return best


class Engine:
    """Thinned buffer plus background refits.

    Parameters
    ----------
    conventions : dict
        Convention options as for :func:`ecompass.normalise.normalise`
        (``mag_units``, ``accel_convention``, axis maps ...; None = detect).
    format_conventions : dict
        What the stream's format fixes (``Recording.conventions``).
    fit_options : dict
        ``model``, ``field_strength``, ``inclination_deg``, ``align`` for
        :func:`ecompass.pipeline.calibrate`.
    capacity : int
        Buffer size, samples.
    target : {"good", "excellent"}
        Level the progress is measured against.
    source : str
        Name used in messages.
    """

    def __init__(self, conventions=None, format_conventions=None, fit_options=None,
                 capacity: int = DEFAULT_CAPACITY, target: str = "good", source: str = "live",
                 interval_s: float = REFIT_INTERVAL_S):
        self.conventions = {k: v for k, v in (conventions or {}).items() if v is not None}
        self.format_conventions = dict(format_conventions or {})
        self.fit_options = dict(fit_options or {})
        self.buffer = ThinnedBuffer(capacity)
        self.target = target
        self.source = source
        self.interval_s = interval_s
        self.status = Status()
        self.received = 0
        self._lock = threading.Lock()
        self._changed = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listeners = []
        self._last_kept = -1

    # ------------------------------------------------------------- samples
    def add(self, t, accel, gyro, mag) -> None:
        """Offer samples (stream units; see :class:`ecompass.live.lineformat.Batch`)."""
        with self._lock:
            self.received += len(t)
            if self.buffer.add(t, accel, gyro, mag):
                self._changed.set()

    # --------------------------------------------------------------- refit
    def refit(self) -> Status:
        """Refit the buffer now (in the caller's thread) and publish the status."""
        with self._lock:
            t, accel, gyro, mag = self.buffer.arrays()
            self._last_kept = self.buffer.kept
        t0 = time.perf_counter()
        st = self._compute(t, accel, gyro, mag)
        st.fit_seconds = time.perf_counter() - t0
        st.refit = self.status.refit + 1
        st.time = time.time()
        self.status = st
        for fn in list(self._listeners):
            fn(st)
        return st

    def _compute(self, t, accel, gyro, mag) -> Status:
        st = Status(kept=len(t))
        if len(t) < 10:
            st.refused = [f"samples: {len(t)} kept so far; turn the sensor slowly through every orientation"]
            return st
        g = None if np.all(~np.isfinite(gyro)) else gyro
        rec = Recording(t - t[0], accel, mag, g, source=self.source, format="live",
                        conventions=dict(self.format_conventions), has_time=True)
        try:
            norm = normalise(rec, inclination_deg=self.fit_options.get("inclination_deg"), **self.conventions)
        except UserError as e:
            st.refused = [f"conventions: {e}"]
            return st
        st.messages = list(norm.messages)
        centre_g = norm.mag.mean(axis=0)
        try:
            run = pipeline.calibrate(norm, **self.fit_options)
        except CalibrationRefused as e:
            st.refused = [e.summary] + list(e.reasons)
            cal = norm.mag - centre_g
        else:
            st.run = run
            cal = apply_calibration(norm.mag, run.calibration.offset, run.calibration.matrix)
            centre_g = np.asarray(run.calibration.offset, float)
            q = run.calibration.quality
            e = q.get("expected_heading_error_deg", {})
            st.heading_error_deg = float(e.get("tilt30") if e.get("tilt30") is not None else np.nan)
            st.heading_error_level_deg = float(e.get("level") if e.get("level") is not None else np.nan)
            with self._lock:
                k = TO_GAUSS[MagUnits(norm.conventions.mag_units)]
                radius_raw = float(np.median(np.linalg.norm(norm.mag - centre_g, axis=1))) / k
                self.buffer.set_sphere(self._to_raw(centre_g, norm), radius_raw)
        st.points = cal
        st.raw = norm.mag
        if st.run is not None:
            c = st.run.calibration
            st.sphere = (np.asarray(c.offset, float), np.asarray(c.matrix, float), float(c.field_strength))
        else:
            st.sphere = (centre_g, np.eye(3), float(np.median(np.linalg.norm(cal, axis=1))))
        st.occupied = guidance.occupied(cal)
        st.motioncal = motioncal_numbers(cal)
        dip = np.nan
        if st.run is not None and st.run.calibration.quality.get("dip_deg") is not None:
            dip = float(st.run.calibration.quality["dip_deg"])
        st.motions = guidance.motions(cal, dip, norm.conventions.frame or "z-down")
        st.level = level_of(st.heading_error_deg, st.kept) if st.run is not None else None
        lim = LEVELS[self.target]
        st.progress = 0.0 if not np.isfinite(st.heading_error_deg) else \
            float(min(1.0, lim / st.heading_error_deg, st.kept / MIN_KEPT))
        return st

    @staticmethod
    def _to_raw(offset_g, norm) -> np.ndarray:
        """A field in body Gauss back to the stream's axes and units (inverse of normalise)."""
        pm = parse_axes(norm.conventions.mag_axes, "--mag-axes")
        return (pm.T @ np.asarray(offset_g)) / TO_GAUSS[MagUnits(norm.conventions.mag_units)]

    # ---------------------------------------------------- background thread
    def on_status(self, fn) -> None:
        """Call ``fn(status)`` after every refit (from the refit thread)."""
        self._listeners.append(fn)

    def start(self) -> None:
        self._thread = threading.Thread(target=self._loop, name="ecompass-live-refit", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._changed.set()
        if self._thread is not None:
            self._thread.join()

    def _loop(self):
        while not self._stop.is_set():
            self._changed.wait()
            if self._stop.is_set():
                break
            self._changed.clear()
            st = self.refit()
            # A slow refit stretches the interval: the fit never takes more than half a core.
            self._stop.wait(max(self.interval_s, st.fit_seconds))
