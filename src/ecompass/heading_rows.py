"""The per-sample heading's rows (heading, roll, pitch, quaternion) for any block of rows.

The per-sample heading (:func:`ecompass.heading_run.run_heading` without
fusion) takes its decisions from the whole recording first: the units, the
refusals, the disturbance test's references and flags. What is left is per
row: a row's heading, roll, pitch and body-to-earth quaternion depend on its
own gravity and field only. :class:`PerSampleRows` computes them for any
block of rows by the same operations as for all rows at once, so the same
bits; :class:`HeadingBlocks` lays a block out as the heading table's columns
in reused buffers, which ``ecompass heading`` formats and writes while the
next block is computed (:meth:`ecompass.write_columns.stream_writer.write_rows`).
"""
from __future__ import annotations

import numpy as np

from .heading import attitude_deg
from .physical import MIN_FIELD_TILT_DEG, X_VERTICAL_PITCH_DEG, field_tilt_deg
from .quaternion import from_triad
from .rows import RowSizes


class PerSampleRows:
    """Heading, roll, pitch and quaternion of the rows of one normalised recording, block by block.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction in body axes (g).
    mag : numpy.ndarray, shape (N, 3)
        Field in body axes (Gauss), calibrated where it is used.
    usable : numpy.ndarray of bool, shape (N,)
        Rows whose field has a heading; the others get NaN heading and quaternion.
    frame : {"z-down", "z-up"}
        Which way body z points when level.
    earth : {"ned", "enu"}
        Earth frame of the quaternion.
    down_norm, mag_norm : numpy.ndarray, shape (N,)
        The row norms of ``down`` (g) and ``mag`` (Gauss), as the caller took them.
    """

    def __init__(self, down, mag, usable, frame: str, earth: str, down_norm, mag_norm):
        self.down, self.mag, self.usable = down, mag, usable
        self.frame, self.earth = frame, earth
        self.down_norm, self.mag_norm = down_norm, mag_norm

    def __len__(self) -> int:
        return len(self.down)

    def compute(self, start: int, stop: int, heading, roll, pitch, q) -> None:
        """Rows ``start:stop`` into the caller's arrays.

        Parameters
        ----------
        start, stop : int
            Row range.
        heading, roll, pitch : numpy.ndarray, shape (stop - start,)
            Contiguous float64 outputs, degrees (heading clockwise from magnetic north, [0, 360)).
        q : numpy.ndarray, shape (stop - start, 4)
            C-contiguous float64 output: body-to-earth quaternion, scalar first.
        """
        d, m = self.down[start:stop], self.mag[start:stop]
        attitude_deg(d, m, self.frame, out=(heading, roll, pitch))
        # A field (nearly) along gravity has no horizontal part to point north: no heading, not noise.
        tilt = field_tilt_deg(d, m, RowSizes(d, self.down_norm[start:stop]), RowSizes(m, self.mag_norm[start:stop]))
        heading[tilt < MIN_FIELD_TILT_DEG] = np.nan
        bad = ~self.usable[start:stop]
        heading[bad] = np.nan
        from_triad(d, m, self.earth, out=q)
        q[bad] = np.nan

    def all(self):
        """``(heading, roll, pitch, q)`` of every row, as :meth:`compute` gives them."""
        n = len(self)
        h, roll, pitch, q = np.empty(n), np.empty(n), np.empty(n), np.empty((n, 4))
        self.compute(0, n, h, roll, pitch, q)
        return h, roll, pitch, q


class HeadingBlocks:
    """The heading table's columns (as :meth:`ecompass.heading_run.HeadingRun.columns`) block by block.

    :meth:`fill` is the ``fill`` of :meth:`ecompass.write_columns.stream_writer.write_rows`: each of its
    slots has its own buffers, reused for every block given that slot. It also counts the rows with no
    heading and those with body +x near vertical, for the command's summary and warning.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds (or sample numbers, as the time column says).
    rows : PerSampleRows
    disturbed : numpy.ndarray of bool, shape (N,)
        The disturbance flag of every row.
    time_name : str
        Name of the time column.
    declination_deg : float, optional
        Adds ``true_heading_deg`` (degrees east).
    """

    def __init__(self, t, rows: PerSampleRows, disturbed, time_name: str = "t", declination_deg=None):
        self.t, self.rows, self.disturbed = t, rows, disturbed
        self.time_name, self.declination_deg = time_name, declination_deg
        self.unusable = 0          # rows whose heading is NaN
        self.x_vertical = 0        # rows with |pitch| > X_VERTICAL_PITCH_DEG
        self._slots = {}

    def _buffers(self, slot: int, k: int):
        b = self._slots.get(slot)
        if b is None or len(b[0]) < k:
            b = self._slots[slot] = (np.empty((4, k)), np.empty((k, 4)))
        cols, q = b
        return cols[0, :k], cols[1, :k], cols[2, :k], cols[3, :k], q[:k]

    def fill(self, start: int, stop: int, slot: int = 0) -> dict:
        """The columns of rows ``start:stop`` (name -> array), in the buffers of ``slot``."""
        h, roll, pitch, dist, q = self._buffers(slot, stop - start)
        self.rows.compute(start, stop, h, roll, pitch, q)
        np.copyto(dist, self.disturbed[start:stop])          # 0.0 / 1.0, as astype(float)
        self.unusable += int(np.count_nonzero(~np.isfinite(h)))
        self.x_vertical += int(np.count_nonzero(np.abs(pitch) > X_VERTICAL_PITCH_DEG))
        cols = {self.time_name: self.t[start:stop], "roll_deg": roll, "pitch_deg": pitch, "heading_deg": h,
                "qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3], "mag_disturbed": dist}
        if self.declination_deg is not None:
            from .wmm import true_heading_deg

            cols["true_heading_deg"] = true_heading_deg(h, self.declination_deg)
        return cols
