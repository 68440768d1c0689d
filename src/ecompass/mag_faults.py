"""Magnetometer rows that are not the field: one reading stuck while the sensor turns.

A stuck sensor (a driver that stops updating, a bus that drops out, a logger
holding its last value) repeats one reading while the sensor turns. The
heading from it stays put while the sensor turns, without a flag (its
strength and dip are the field's), and a calibration fitted through it is
bent. Such rows are kept as NaN, as :mod:`ecompass.plausible` does, and said.

The screen looks first at an evenly thinned subset of the rows, so that a
long log pays for the full rows only where a run shows.

A clipped (saturated) axis is not screened here: on quantised sensors (the
Phidgets of the ROS bag) an axis's extreme value recurs on tens of rows with
the field's strength changed by hard iron alone, like a clip. A real range
(0.88 G and more) clips only a field far stronger than the Earth's, which the
heading's |m| test flags.
"""
from __future__ import annotations

import numpy as np

from .rows import row_norm

#: Rows the screens look at first (evenly thinned).
SCREEN_ROWS = 100_000
#: A reading repeated on this many consecutive rows or more, while the accelerometer turns by
#: STUCK_TURN_DEG, is stuck (a magnetometer slower than the rows repeats a reading 2-4 times).
STUCK_ROWS = 100
STUCK_TURN_DEG = 10.0


def _rows_text(mask: np.ndarray) -> str:
    idx = np.flatnonzero(mask)
    return f"data rows {idx[0] + 1}-{idx[-1] + 1}" if idx.size > 1 else f"data row {idx[0] + 1}"


def stuck_rows(down: np.ndarray, mag: np.ndarray) -> tuple[np.ndarray, list]:
    """Runs of one repeated reading while the accelerometer turns (see the module notes).

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, g, body axes.
    mag : numpy.ndarray, shape (N, 3)
        Field, Gauss, body axes.

    Returns
    -------
    mask : numpy.ndarray of bool, shape (N,)
    messages : list of str
    """
    n = len(mag)
    mask = np.zeros(n, bool)
    step = max(1, n // SCREEN_ROWS)
    if n < STUCK_ROWS:
        return mask, []
    sub = np.ascontiguousarray(mag[::step])
    same = np.all(sub[1:] == sub[:-1], axis=1)
    # Runs of the thinned rows equal to the one before: a stuck run of STUCK_ROWS rows gives STUCK_ROWS/step.
    edges = np.diff(np.concatenate([[0], same.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    long = (ends - starts) * step >= STUCK_ROWS
    runs = 0
    for s, e in zip(starts[long], ends[long]):
        lo, hi = s * step, min(n, e * step + 1)
        # Widen to the full rows that repeat the reading.
        v = mag[lo]
        while lo > 0 and np.array_equal(mag[lo - 1], v):
            lo -= 1
        while hi < n and np.array_equal(mag[hi], v):
            hi += 1
        if not np.all(mag[lo:hi] == v) or not np.all(np.isfinite(v)):
            continue
        d = down[lo:hi]
        nd = row_norm(d)
        ok = np.isfinite(nd) & (nd > 0)
        if ok.sum() < 2:
            continue
        u = d[ok] / nd[ok, None]
        turn = float(np.degrees(np.arccos(np.clip(np.min(u @ u[0]), -1.0, 1.0))))
        if turn >= STUCK_TURN_DEG:
            mask[lo:hi] = True
            runs += 1
    if not runs:
        return mask, []
    return mask, [f"magnetometer: {np.count_nonzero(mask)} rows in {runs} run{'s' if runs > 1 else ''} "
                  f"({_rows_text(mask)}) repeat one reading while the accelerometer turns by "
                  f"{STUCK_TURN_DEG:.0f} deg or more: the sensor is stuck there; those rows are treated as missing "
                  "(NaN)"]
