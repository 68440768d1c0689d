"""The live flow: source -> line decoder -> recorder -> engine -> views, and when to stop.

:class:`Session` reads in its own thread, so neither the refits nor the
views can hold a sample back; the views read the engine's published
:class:`~ecompass.live.engine.Status` and the session's counters.
"""
from __future__ import annotations

import collections
import datetime as _dt
import threading
import time

import numpy as np

from .. import calfile
from ..errors import UserError
from .engine import LEVELS, Engine
from .lineformat import LineDecoder
from .lines import LineSplitter
from .recorder import Recorder

#: Seconds over which the sample rate is measured.
RATE_WINDOW_S = 2.0
#: Flags that carry a convention into the recording's "calibrate with" note.
FLAG_NAMES = {"accel_convention": "--accel-convention", "mag_units": "--mag-units", "accel_units": "--accel-units",
              "accel_axes": "--accel-axes", "mag_axes": "--mag-axes", "frame": "--frame"}


class Session:
    """One live calibration.

    Parameters
    ----------
    source : ecompass.live.sources.Source
    engine_options : dict
        ``conventions``, ``fit_options``, ``capacity``, ``target``, ``interval_s`` for :class:`Engine`.
    record : str, optional
        ``--record`` path.
    mag_scale, accel_scale : float, optional
        Counts per unit (``--mag-scale``/``--accel-scale``): stream values are divided by them.
    """

    def __init__(self, source, engine_options=None, record=None, mag_scale=None, accel_scale=None):
        self.source = source
        self.splitter = LineSplitter()
        self.decoder = LineDecoder()
        self.engine_options = dict(engine_options or {})
        for name, v in (("--mag-scale", mag_scale), ("--accel-scale", accel_scale)):
            if v is not None and not (np.isfinite(v) and v > 0):
                raise UserError(f"{name} {v}: give the counts per unit, a positive number")
        self.mag_scale, self.accel_scale = mag_scale, accel_scale
        self.recorder = Recorder(record) if record else None
        self.engine: Engine | None = None
        if source.kind == "samples":
            self._make_engine(source.conventions)
        self.t0 = time.monotonic()
        self.samples = 0
        self.last_arrival = None
        self._arrivals = collections.deque()
        # The reader thread counts arrivals while the views' threads read the rate and the counts.
        self._counts_lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = None
        self.error = None
        self.notes = []

    # ------------------------------------------------------------- set-up
    def _make_engine(self, format_conventions):
        eo = self.engine_options
        self.engine = Engine(eo.get("conventions"), format_conventions, eo.get("fit_options"),
                             eo.get("capacity", 400), eo.get("target", "good"), self.source.spec,
                             eo.get("interval_s", 0.5))
        self.engine.start()
        if self.recorder is not None:
            self.recorder.set_notes(self._record_notes(format_conventions))

    def _record_notes(self, fmt_conv):
        conv = dict(fmt_conv)
        conv.update({k: v for k, v in (self.engine_options.get("conventions") or {}).items() if v is not None})
        flags = " ".join(f"{FLAG_NAMES[k]} {v}" for k, v in conv.items() if k in FLAG_NAMES)
        fmt = self.decoder.format.describe() if self.decoder.format else self.source.describe()
        return [f"ecompass live recording of {self.source.spec}, started "
                f"{_dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')}",
                f"format: {fmt}",
                "columns: t in s (the stream's own, or the arrival time); accelerometer and magnetometer in "
                "the stream's units" + (" after --mag-scale/--accel-scale" if self.mag_scale or self.accel_scale
                                        else "") + "; gyro in rad/s (nan when the stream has none)",
                "calibrate with: ecompass calibrate THIS_FILE" + (" " + flags if flags else "")]

    # --------------------------------------------------------------- loop
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="ecompass-live-reader", daemon=True)
        self._thread.start()

    def _run(self):
        self.source.reader_running = True
        try:
            while not self._stop.is_set() and not self.source.finished:
                self.step(0.05)
        except Exception as e:    # shown by the view and re-raised by stop(); never a silent death
            self.error = e
        finally:
            self.source.reader_running = False

    def step(self, timeout: float) -> int:
        """Read once and hand the samples on; returns how many arrived."""
        data = self.source.read(timeout)
        now = time.monotonic()
        if self.source.kind == "bytes":
            lines = self.splitter.feed(data) if data else []
            if self.source.finished:
                lines += self.splitter.flush()
            fmt_before = self.decoder.format
            with self._counts_lock:
                batch = self.decoder.feed(lines) if lines else None
                self.decoder.counts["overlong"] = self.splitter.overlong
            if fmt_before is None and self.decoder.format is not None:
                self._make_engine(self.decoder.format.conventions)
        else:
            batch = data
        n = 0 if batch is None else len(batch)
        if n:
            t = batch.t.copy()
            miss = ~np.isfinite(t)
            t[miss] = now - self.t0
            accel = batch.accel / self.accel_scale if self.accel_scale else batch.accel
            mag = batch.mag / self.mag_scale if self.mag_scale else batch.mag
            if self.recorder is not None:
                self.recorder.add(t, accel, batch.gyro, mag)
            self.engine.add(t, accel, batch.gyro, mag)
            self.samples += n
            self.last_arrival = now
            with self._counts_lock:
                self._arrivals.append((now, n))
        if self.recorder is not None and now - self.recorder._last >= 0.5:
            self.recorder.flush()
        with self._counts_lock:
            while self._arrivals and now - self._arrivals[0][0] > RATE_WINDOW_S:
                self._arrivals.popleft()
        return n

    def rate_hz(self) -> float:
        with self._counts_lock:
            arrivals = list(self._arrivals)
        if not arrivals:
            return 0.0
        span = max(time.monotonic() - arrivals[0][0], 1e-3)
        return sum(n for _, n in arrivals) / max(span, RATE_WINDOW_S / 4)

    def stop(self) -> None:
        """Stop reading and refitting; flush and close the recording."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
        if self.engine is not None:
            self.engine.stop()
        if self.recorder is not None:
            self.recorder.close()

    def close(self) -> None:
        """Close the source (after :meth:`stop`, and after sending back)."""
        self.source.close()

    # ----------------------------------------------------------- results
    def final_status(self):
        """One last refit on everything kept (after :meth:`stop`)."""
        if self.engine is None:
            return None
        return self.engine.refit()

    def health(self) -> dict:
        with self._counts_lock:
            d = dict(self.decoder.counts)
        return {"source": self.source.describe(), "state": self.source.state, "rate_hz": self.rate_hz(),
                "samples": self.samples, "skipped": dict((k, v) for k, v in d.items() if k != "samples"),
                "reconnects": self.source.reconnects,
                "format": self.decoder.format.describe() if self.decoder.format else
                ("samples in the source's own units" if self.source.kind == "samples" else "detecting the line format"),
                "recorded": None if self.recorder is None else self.recorder.rows}


def write_calibration(status, path: str, inputs=()) -> str:
    """Write ``status``'s calibration atomically; returns the line to print."""
    if status is None or status.run is None:
        raise UserError("no calibration to write: " + ("; ".join(status.refused) if status else "no samples"))
    calfile.save(status.calibration, path, inputs=inputs)
    lvl = status.level or "below good"
    return (f"wrote {path}: expected heading error {status.heading_error_deg:.2f} deg at 30 deg tilt "
            f"({lvl}; good <= {LEVELS['good']} deg, excellent <= {LEVELS['excellent']} deg), "
            f"{status.kept} kept samples")
