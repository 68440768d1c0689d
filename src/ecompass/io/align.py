"""Time alignment shared by the log readers.

Logs carry the magnetometer and the IMU as separate streams, usually at
different rates (a PX4 log: about 98 Hz against 248 Hz), with NaNs and
frozen (repeated) values in between. The output follows the magnetometer:
one row per *new* magnetometer sample, with the accelerometer (and gyro)
interpolated linearly onto its timestamps.

Rules, in order:

1. A magnetometer sample that is not a reading (NaN, inf or all-zero) is
   dropped (``dropped['nan']``).
2. A magnetometer sample identical on all three axes to the previous kept
   one is stale: the driver re-published an old value under a new
   timestamp. It is dropped (``dropped['stale']``), the first of the run is
   kept.
3. IMU rows that are not finite are removed before interpolating
   (``dropped['imu_nan']``), so they open a gap.
4. A magnetometer sample is interpolated only between two IMU samples at
   most ``max_gap_s`` apart; never extrapolated before the first or after
   the last IMU sample, never bridged across a gap (``dropped['gap']``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError
from ..recording import ImuStream, Recording

#: An IMU interval longer than this many median intervals is a gap.
GAP_FACTOR = 5.0
#: Fewer usable rows than this from a log means a truncated or nearly empty file.
MIN_ROWS = 10


@dataclass
class Aligned:
    """Streams on the magnetometer time base.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Magnetometer timestamps, seconds, in the file's own clock.
    accel : numpy.ndarray, shape (N, 3)
        Accelerometer interpolated onto ``t``, the file's units.
    mag : numpy.ndarray, shape (N, 3)
        Magnetometer, the file's units.
    gyro : numpy.ndarray, shape (N, 3) or None
        Gyro interpolated onto ``t``, rad/s.
    dropped : dict
        ``nan``, ``stale``, ``gap`` (magnetometer samples) and ``imu_nan``
        (IMU rows) removed.
    rates_hz : dict
        ``accel``: IMU samples per second; ``mag``: magnetometer samples per
        second as logged; ``mag_kept``: after dropping.
    imu_t : numpy.ndarray, shape (K,)
        The IMU's own timestamps, seconds, same clock as ``t``: finite rows
        only, in time order, one per timestamp (what was interpolated from).
    imu_accel : numpy.ndarray, shape (K, 3)
        Accelerometer at ``imu_t``, the file's units.
    imu_gyro : numpy.ndarray, shape (K, 3) or None
        Gyro at ``imu_t``, rad/s.
    """

    t: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    gyro: np.ndarray | None
    dropped: dict = field(default_factory=dict)
    rates_hz: dict = field(default_factory=dict)
    imu_t: np.ndarray | None = None
    imu_accel: np.ndarray | None = None
    imu_gyro: np.ndarray | None = None


def _rate(t: np.ndarray) -> float:
    """Samples per second over the span of ``t`` (NaN for fewer than two)."""
    t = t[np.isfinite(t)]
    if t.size < 2 or t[-1] <= t[0]:
        return float("nan")
    return float((t.size - 1) / (t.max() - t.min()))


def stale_mask(mag: np.ndarray) -> np.ndarray:
    """Rows equal on all axes to the previous row (the first of a run is not stale).

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Valid (finite) magnetometer rows in time order, any units.
    """
    out = np.zeros(len(mag), dtype=bool)
    if len(mag) > 1:
        out[1:] = np.all(mag[1:] == mag[:-1], axis=1)
    return out


def align(t_mag, mag, t_imu, accel, gyro=None, *, max_gap_s: float | None = None,
          drop_stale: bool = True) -> Aligned:
    """Put the IMU on the magnetometer's timestamps.

    Parameters
    ----------
    t_mag : array_like, shape (M,)
        Magnetometer timestamps, seconds (any origin, same clock as ``t_imu``).
    mag : array_like, shape (M, 3)
        Magnetometer samples, the file's units.
    t_imu : array_like, shape (K,)
        IMU timestamps, seconds.
    accel : array_like, shape (K, 3)
        Accelerometer samples, the file's units.
    gyro : array_like, shape (K, 3), optional
        Gyro samples on the IMU timestamps, rad/s.
    max_gap_s : float, optional
        Longest IMU interval to interpolate across, seconds. Default:
        ``GAP_FACTOR`` times the median IMU interval.
    drop_stale : bool
        Drop repeated magnetometer values (see the module notes).

    Returns
    -------
    Aligned
    """
    t_mag = np.asarray(t_mag, float).reshape(-1)
    mag = np.asarray(mag, float).reshape(-1, 3)
    t_imu = np.asarray(t_imu, float).reshape(-1)
    accel = np.asarray(accel, float).reshape(-1, 3)
    gyro = None if gyro is None else np.asarray(gyro, float).reshape(-1, 3)
    dropped = {"nan": 0, "stale": 0, "gap": 0, "imu_nan": 0}
    rates = {"accel": _rate(t_imu), "mag": _rate(t_mag)}

    # IMU: finite rows, time order, one row per timestamp (np.interp needs increasing x).
    ok = np.isfinite(t_imu) & np.all(np.isfinite(accel), axis=1)
    if gyro is not None:
        ok &= np.all(np.isfinite(gyro), axis=1)
    dropped["imu_nan"] = int((~ok).sum())
    order = np.argsort(t_imu[ok], kind="stable")
    ti = t_imu[ok][order]
    ai = accel[ok][order]
    gi = None if gyro is None else gyro[ok][order]
    if ti.size:
        first = np.r_[True, np.diff(ti) > 0]
        ti, ai = ti[first], ai[first]
        gi = None if gi is None else gi[first]

    # Magnetometer: real readings, time order, stale repeats out.
    good = np.isfinite(t_mag) & np.all(np.isfinite(mag), axis=1) & np.any(mag != 0, axis=1)
    dropped["nan"] = int((~good).sum())
    order = np.argsort(t_mag[good], kind="stable")
    tm = t_mag[good][order]
    mm = mag[good][order]
    if drop_stale and tm.size:
        st = stale_mask(mm)
        dropped["stale"] = int(st.sum())
        tm, mm = tm[~st], mm[~st]

    if ti.size < 2:
        keep = np.zeros(tm.size, dtype=bool)
        if ti.size == 1:
            keep = tm == ti[0]
    else:
        dt = np.diff(ti)
        gap = GAP_FACTOR * float(np.median(dt)) if max_gap_s is None else float(max_gap_s)
        k = np.searchsorted(ti, tm, side="right") - 1          # IMU sample at or before
        exact = (k >= 0) & (ti[np.clip(k, 0, ti.size - 1)] == tm)
        inside = (k >= 0) & (k < ti.size - 1)
        short = np.zeros(tm.size, dtype=bool)
        short[inside] = dt[k[inside]] <= gap
        keep = exact | (inside & short)
    dropped["gap"] = int((~keep).sum())
    tm, mm = tm[keep], mm[keep]
    acc = np.column_stack([np.interp(tm, ti, ai[:, j]) for j in range(3)]) if tm.size else np.empty((0, 3))
    gyr = None
    if gi is not None:
        gyr = np.column_stack([np.interp(tm, ti, gi[:, j]) for j in range(3)]) if tm.size else np.empty((0, 3))
    rates["mag_kept"] = _rate(tm)
    return Aligned(tm, acc, mm, gyr, dropped, rates, ti, ai, gi)


def to_recording(path: str, fmt: str, al: Aligned, conventions: dict, info: dict,
                 has_time: bool = True) -> Recording:
    """Wrap aligned streams as a :class:`Recording` with ``t`` from 0 and the standard info keys.

    Parameters
    ----------
    path : str
        Source file, for messages.
    fmt : str
        Format name (``ulog``, ``dataflash``, ``rosbag`` ...).
    al : Aligned
        Output of :func:`align`.
    conventions : dict
        What the format defines (see :class:`ecompass.conventions.Conventions`).
    info : dict
        Reader notes; ``rates_hz``, ``duration_s``, ``dropped``, ``rows``,
        ``t0_s`` and ``notes`` are added.
    has_time : bool
        Whether the times came from the file (False: sample numbers).
    """
    d = al.dropped
    why = f"{d['nan']} not a reading, {d['stale']} repeated, {d['gap']} outside the IMU data"
    total = al.t.size + d["nan"] + d["stale"] + d["gap"]
    if total < MIN_ROWS:
        raise UserError(f"{path}: only {total} magnetometer samples in the file; it is truncated or holds "
                        "too little data")
    if al.t.size == 0:
        raise UserError(f"{path}: no magnetometer sample has accelerometer data around it ({why}); "
                        "check that the file holds both sensors")
    if al.t.size < MIN_ROWS:
        raise UserError(f"{path}: only {al.t.size} usable magnetometer samples ({why}); the file is truncated "
                        "or holds too little usable data")
    t0 = float(al.t[0])
    info = dict(info)
    info.setdefault("notes", [])
    info["rows"] = int(al.t.size)
    info["t0_s"] = t0
    info["duration_s"] = float(al.t[-1] - t0)
    info["rates_hz"] = {k: (None if not np.isfinite(v) else round(float(v), 3)) for k, v in al.rates_hz.items()}
    info["dropped"] = dict(al.dropped)
    if not has_time:
        # Sample numbers, not seconds: no duration or rate to state.
        info["duration_s"] = None
        info["rates_hz"] = {k: None for k in info["rates_hz"]}
    imu = None
    if al.imu_t is not None and al.imu_t.size:
        imu = ImuStream(al.imu_t - t0, al.imu_accel, al.imu_gyro)
    conventions = dict(conventions)
    if al.gyro is not None:
        conventions.setdefault("gyro_units", "rad/s")
    return Recording(al.t - t0, al.accel, al.mag, al.gyro, source=path, format=fmt,
                     conventions=conventions, info=info, has_time=has_time, imu=imu)
