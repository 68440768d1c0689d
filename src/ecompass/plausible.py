"""Samples no real sensor can produce: screened out before anything is fitted.

A magnetometer saturates at a few tens of Gauss and an accelerometer at a
few hundred g. A value far past that (one corrupt row of 1e300, a bit flip
in a binary log) is not a measurement: it would overflow the fit's sums into
``inf`` and make its linear algebra fail. Such rows are kept, as NaN, so
that row numbers and timestamps still line up, and the count is reported.
"""
from __future__ import annotations

import numpy as np

from .errors import UserError
from .rows import row_finite, row_max_abs

#: |m| beyond this (Gauss) is no magnetometer reading: the widest common parts (AK09916, MMC5983,
#: LIS3MDL) saturate at 16-49 G; the calibration loader uses the same bound for offsets.
MAX_FIELD_GAUSS = 100.0
#: |a| beyond this (g) is no accelerometer reading: high-g parts saturate at 200-400 g.
MAX_ACCEL_G = 1000.0
#: Body rate beyond this (rad/s) is no gyro reading: the widest parts saturate near 70 rad/s (4000 dps).
MAX_GYRO_RAD_S = 1000.0


def screen(down: np.ndarray, mag: np.ndarray, gyro: np.ndarray | None = None,
           source: str = "") -> tuple[np.ndarray, np.ndarray, np.ndarray | None, list[str]]:
    """Replace rows with physically impossible values by NaN.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, g, body axes.
    mag : numpy.ndarray, shape (N, 3)
        Field, Gauss, body axes.
    gyro : numpy.ndarray, shape (N, 3), optional
        Body rates, rad/s.
    source : str
        File name for the messages.

    Returns
    -------
    down, mag, gyro : numpy.ndarray
        Copies with the impossible rows set to NaN (the inputs when there are none).
    messages : list of str
        One line naming how many rows were set aside and why.

    Raises
    ------
    UserError
        When most finite rows are impossible: then it is the units, not a few bad rows.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        # max |component| instead of the norm: the norm of 1e300 overflows to inf.
        m_big = row_max_abs(mag) > MAX_FIELD_GAUSS
        a_big = row_max_abs(down) > MAX_ACCEL_G
        g_big = np.zeros(len(mag), bool) if gyro is None else row_max_abs(gyro) > MAX_GYRO_RAD_S
    bad = m_big | a_big | g_big
    n_bad = int(bad.sum())
    if n_bad == 0:
        return down, mag, gyro, []
    where = f"{source}: " if source else ""
    finite = row_finite(mag) & row_finite(down)
    if n_bad > 0.5 * max(int(finite.sum()), 1):
        what = "magnetometer" if m_big.sum() >= a_big.sum() else "accelerometer"
        flag = "--mag-units" if what == "magnetometer" else "--accel-units"
        raise UserError(f"{where}{n_bad} of {len(bad)} rows have {what} values no sensor can read "
                        f"(beyond {MAX_FIELD_GAUSS:g} G / {MAX_ACCEL_G:g} g after unit conversion); "
                        f"check {flag} and the file's columns")
    first = int(np.argmax(bad))
    parts = [f"{int(x.sum())} {name}" for x, name in ((m_big, "magnetometer"), (a_big, "accelerometer"),
                                                     (g_big, "gyro")) if x.any()]
    rows = "1 row (data row" if n_bad == 1 else f"{n_bad} rows (first: data row"
    msg = (f"{where}{rows} {first + 1}) {'has' if n_bad == 1 else 'have'} values no sensor can read "
           f"({', '.join(parts)} beyond {MAX_FIELD_GAUSS:g} G, {MAX_ACCEL_G:g} g or {MAX_GYRO_RAD_S:g} rad/s): "
           "treated as missing (NaN)")
    down = down.copy()
    mag = mag.copy()
    down[bad] = np.nan
    mag[bad] = np.nan
    if gyro is not None:
        gyro = gyro.copy()
        gyro[bad] = np.nan
    return down, mag, gyro, [msg]
