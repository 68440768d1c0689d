"""Per-log measurements behind the fleet verdicts: field statistics, heading against the gyro.

Plain numpy functions on normalised arrays (body axes, g, Gauss, rad/s, s).
"""
from __future__ import annotations

import numpy as np

from ..fit.static import static_mask, unit_down
from ..heading import heading_deg

#: Window over which heading change and gyro yaw are compared, s.
GYRO_WINDOW_S = 1.0
#: Heading is compared only while body x stays within this of the horizontal (cos of pitch).
MIN_COS_PITCH = 0.5


def field_stats(down: np.ndarray, mag: np.ndarray, gyro: np.ndarray | None = None) -> dict:
    """Field strength, inclination and their steadiness.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, g.
    mag : numpy.ndarray, shape (N, 3)
        Field, Gauss.
    gyro : numpy.ndarray, shape (N, 3), optional
        Body rates, rad/s (quasi-static gating of the inclination).

    Returns
    -------
    dict
        ``field_g`` (median |m|), ``residual_pct`` (RMS of |m| - mean over the mean, %),
        ``field_change_pct`` ((99.5th - 0.5th percentile) / 0.5th percentile of |m|, %) and
        ``inclination_deg`` (median dip on quasi-static samples, down positive).
    """
    n = np.linalg.norm(mag, axis=1)
    ok = np.isfinite(n) & np.all(np.isfinite(down), axis=1) & (n > 0)
    if ok.sum() < 3:
        return {"field_g": np.nan, "residual_pct": np.nan, "field_change_pct": np.nan, "inclination_deg": np.nan}
    nn = n[ok]
    lo, hi = np.percentile(nn, [0.5, 99.5])
    st = static_mask(down[ok], None if gyro is None else gyro[ok])
    if st.sum() < 3:
        st = np.ones(int(ok.sum()), bool)
    du = unit_down(down[ok])
    dip = np.degrees(np.arcsin(np.clip(np.einsum("ij,ij->i", du, mag[ok]) / nn, -1, 1)))
    return {"field_g": float(np.median(nn)), "residual_pct": float(100 * np.std(nn) / np.mean(nn)),
            "field_change_pct": float(100 * (hi - lo) / lo), "inclination_deg": float(np.median(dip[st]))}


def _euler_yaw_rate(down: np.ndarray, gyro: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """Heading rate (rad/s) from body rates and the gravity direction, and cos(pitch).

    With roll ``phi`` and pitch ``theta`` of a z-down body (ZYX angles, the heading
    of body +x is their yaw): ``yaw' = (w_y sin(phi) + w_z cos(phi)) / cos(theta)``.
    A z-up body is turned about x first (y and z negated), which keeps the heading.
    """
    d = unit_down(down)
    w = np.asarray(gyro, float)
    if frame == "z-up":
        flip = np.array([1.0, -1.0, -1.0])
        d, w = d * flip, w * flip
    phi = np.arctan2(d[:, 1], d[:, 2])
    cth = np.sqrt(np.clip(1 - d[:, 0] ** 2, 0, 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        rate = (w[:, 1] * np.sin(phi) + w[:, 2] * np.cos(phi)) / cth
    return rate, cth


def heading_vs_gyro(t: np.ndarray, down: np.ndarray, mag: np.ndarray, gyro: np.ndarray | None,
                    frame: str = "z-down", window_s: float = GYRO_WINDOW_S) -> dict:
    """RMS difference between the heading's change and the gyro's yaw over windows.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down, mag : numpy.ndarray, shape (N, 3)
        Gravity direction (g) and calibrated field (Gauss), body axes.
    gyro : numpy.ndarray, shape (N, 3) or None
        Body rates, rad/s.
    frame : {"z-down", "z-up"}
    window_s : float
        Window length, s.

    Returns
    -------
    dict
        ``rms_deg`` (NaN when not checked), ``windows`` and ``reason``.
    """
    if gyro is None:
        return {"rms_deg": np.nan, "windows": 0, "reason": "not checked: the log has no gyro"}
    h = np.radians(heading_deg(down, mag))
    rate, cth = _euler_yaw_rate(down, gyro, frame)
    t = np.asarray(t, float)
    ok = np.isfinite(h) & np.isfinite(rate) & (cth > MIN_COS_PITCH) & np.isfinite(t)
    dt = np.diff(t)
    step_ok = ok[1:] & ok[:-1] & (dt > 0)
    dh = np.where(step_ok, np.angle(np.exp(1j * np.diff(h))), np.nan)
    dg = np.where(step_ok, 0.5 * (rate[1:] + rate[:-1]) * dt, np.nan)
    med = float(np.median(dt[dt > 0])) if np.any(dt > 0) else np.nan
    if not np.isfinite(med):
        return {"rms_deg": np.nan, "windows": 0, "reason": "not checked: no time stamps"}
    per = max(1, int(round(window_s / med)))
    nwin = dh.size // per
    if nwin < 3:
        return {"rms_deg": np.nan, "windows": 0, "reason": "not checked: the log is too short"}
    a = dh[:nwin * per].reshape(nwin, per).sum(axis=1)      # NaN when any step is unusable
    b = dg[:nwin * per].reshape(nwin, per).sum(axis=1)
    use = np.isfinite(a) & np.isfinite(b)
    if use.sum() < 3:
        return {"rms_deg": np.nan, "windows": int(use.sum()),
                "reason": "not checked: too few windows with body x near the horizontal"}
    diff = np.degrees(np.angle(np.exp(1j * (a[use] - b[use]))))
    rms = float(np.sqrt(np.mean(diff ** 2)))
    return {"rms_deg": rms, "windows": int(use.sum()),
            "reason": f"heading change against gyro yaw: {rms:.2f} deg RMS over {int(use.sum())} windows of "
                      f"{window_s:g} s"}


def heading_difference_rms(down: np.ndarray, mag_a: np.ndarray, mag_b: np.ndarray) -> float:
    """RMS of the wrapped heading difference between two corrections of the same samples, degrees."""
    ha, hb = heading_deg(down, mag_a), heading_deg(down, mag_b)
    d = (ha - hb + 180.0) % 360.0 - 180.0
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d ** 2))) if d.size else float("nan")
