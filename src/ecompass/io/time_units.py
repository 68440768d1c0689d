"""The units of a table's time column when its name states none (``t``, ``time``, ``timestamp``).

A table's time column is read as seconds unless its name says otherwise
(``t_ms``, ``time_us``, ``timestamp_ns``: :data:`ecompass.io.columns.TIME_UNITS`).
Many logs store milliseconds (an Arduino's ``millis()``) or microseconds (PX4's
``ulog2csv`` ``timestamp``) under a bare name; read as seconds, every time the
tool writes (the ``t`` column, the disturbance spans) is 1000 times too long and
the gyro integrates 1000 times too far. So the step between rows decides:

* a median step below :data:`SECONDS_MAX_STEP` (2) is seconds (an IMU log
  samples at 0.5 Hz or faster);
* up to :data:`MS_MAX_STEP` (500) milliseconds (2-500 Hz);
* up to :data:`US_MAX_STEP` (2e6) microseconds (0.5 Hz-2 kHz);
* beyond, nanoseconds.

The decision is said with the rate it gives, and ``--time-units s|ms|us|ns``
overrides it. Formats that define their time (ULog, DataFlash, bags) and
names that state a unit are never changed.
"""
from __future__ import annotations

import numpy as np

from ..errors import UserError
from ..median import median

#: Seconds per unit.
SECONDS_PER = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
CHOICES = tuple(SECONDS_PER)
#: Median step (in the column's own numbers) from which a bare time column is not seconds.
SECONDS_MAX_STEP = 2.0
#: ... up to which it is milliseconds (2 Hz at most), then microseconds up to US_MAX_STEP (0.5 Hz).
MS_MAX_STEP = 500.0
US_MAX_STEP = 2e6


def median_step(t: np.ndarray) -> float | None:
    """Median of the positive steps between consecutive finite times (None when there are none)."""
    t = np.asarray(t, float)
    fin = np.isfinite(t)
    # The usual column (every time finite, every step forward) is used as it is, not copied twice.
    d = np.diff(t if fin.all() else t[fin])
    pos = d > 0
    if not pos.all():
        d = d[pos]
    return float(median(d, overwrite=True)) if d.size else None


def detect(step: float) -> str:
    """The unit of a bare time column from its median step (see the module notes)."""
    if step < SECONDS_MAX_STEP:
        return "s"
    if step < MS_MAX_STEP:
        return "ms"
    return "us" if step < US_MAX_STEP else "ns"


def decide(rec, given: str | None) -> tuple[float, str | None]:
    """Factor to seconds for ``rec.t``, and the note that says so (None when nothing changes).

    Parameters
    ----------
    rec : ecompass.recording.Recording
        As read; a table's ``info`` names its time column (``time_column``) and the scale its
        name stated (``time_scale``, 1 when none).
    given : {"s", "ms", "us", "ns", "auto"} or None
        ``--time-units``.
    """
    col = rec.info.get("time_column")
    stated = rec.info.get("time_scale", 1.0) != 1.0
    step = median_step(rec.t) if col is not None and not stated else None
    if step is not None:
        # For the gyro check, which can tell from the rotation that the unit is wrong (wrong_time_text).
        rec.info["time_units"] = {"column": col, "step": step, "detected": detect(step),
                                  "unit": given if given in SECONDS_PER else detect(step),
                                  "given": given in SECONDS_PER}
    if given not in (None, "auto"):
        if given not in SECONDS_PER:
            raise UserError(f"--time-units {given!r}: use one of {'|'.join(CHOICES)}")
        if col is None:
            # A table (its columns are named in info) without one, or a format whose times are its own.
            why = ("the file has no time column (give --rate HZ)" if "columns" in rec.info
                   else f"the {rec.format} format defines its own times")
            raise UserError(f"{rec.source}: --time-units {given}: {why}; drop --time-units")
        if stated:
            raise UserError(f"{rec.source}: --time-units {given}: the column name {col!r} states its unit; drop "
                            "--time-units, or rename the column to t")
        return SECONDS_PER[given], (f"time: column {col!r} read as {given} (--time-units {given})"
                                    if given != "s" else None)
    if step is None:
        return 1.0, None
    unit = detect(step)
    if unit == "s":
        return 1.0, None
    f = SECONDS_PER[unit]
    return f, (f"time: column {col!r} steps by {step:.4g} (median); read as seconds that is {1 / step:.3g} Hz, so "
               f"it is read as {unit} ({1 / (step * f):.4g} Hz); override with --time-units "
               f"{'|'.join(CHOICES)}")


def wrong_time_text(info: dict | None, factor: float, ts: float, evidence: str) -> str:
    """The refusal when the sensors show the times are ``factor`` off: what was read, what fits, what to give.

    Parameters
    ----------
    info : dict or None
        ``Recording.info['time_units']`` (None: the format's own times, or a column whose name states its unit).
    factor : float
        True seconds per second as read.
    ts : float
        Median time step as read, seconds.
    evidence : str
        What shows it (the gyro's rotation against the accelerometer and magnetometer's).
    """
    rate_read, rate = 1.0 / ts, 1.0 / (ts * factor)
    fit = None
    if info is not None:
        want = SECONDS_PER[info["unit"]] * factor
        fit = next((u for u, sp in SECONDS_PER.items() if abs(np.log(sp / want)) < 0.1), None)
    if fit is None:
        return (f"the times disagree with the sensors: {evidence}, so the times as read ({rate_read:.4g} Hz) are "
                f"{max(factor, 1 / factor):.4g} times too {'short' if factor > 1 else 'long'} ({rate:.4g} Hz by the "
                "rotation); check the file's time stamps, or give --fusion off for the per-sample heading")
    col, unit = info["column"], info["unit"]
    said = (f"--time-units {unit} disagrees with the data" if info["given"] else
            f"time: column {col!r} was read as {unit} (median step {info['step']:.4g}, {rate_read:.4g} Hz)")
    fix = f"give --time-units {fit}" + (" (or leave it out to detect)" if info["given"] and fit == info["detected"]
                                        else "")
    return (f"{said}: {evidence}: the column {col!r} fits {fit} (median step {info['step']:.4g}, "
            f"{rate:.4g} Hz); {fix}")


def apply(rec, factor: float, note: str | None):
    """``rec`` with its times in seconds (in place) and the note among its reader warnings."""
    if factor != 1.0:
        rec.t = rec.t * factor
        if "t0_s" in rec.info:
            rec.info["t0_s"] = rec.info["t0_s"] * factor     # the origin is on the same clock
    if note:
        rec.info["warnings"] = [note] + list(rec.info.get("warnings", []))
    return rec


def resolve(rec, given: str | None):
    """:func:`decide` and :func:`apply` on a whole recording."""
    return apply(rec, *decide(rec, given))


def resolve_chunks(chunks, given: str | None):
    """The first chunk decides for the whole file; every chunk gets the same factor."""
    factor = None
    for rec in chunks:
        if factor is None:
            factor, note = decide(rec, given)
            apply(rec, factor, note)
        else:
            apply(rec, factor, None)
        yield rec
