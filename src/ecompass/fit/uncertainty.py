"""From parameter covariance to expected heading error.

The fit's covariance says how well each parameter is determined; what a
user needs is what that does to the heading. We propagate it, to first
order, through the heading of a set of test attitudes: 24 headings level,
and the same headings at 30 deg of tilt in eight tilt directions, in the
field the fit found (its dip angle).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..heading import heading_deg
from .geometric import Spec, central_difference, unpack


def test_attitudes(tilt_deg: float, headings: int = 24, directions: int = 8):
    """Body-to-NED attitudes (a scipy ``Rotation``): evenly spaced headings at one tilt (degrees)."""
    from scipy.spatial.transform import Rotation

    yaw = np.arange(headings) * 360.0 / headings
    if tilt_deg == 0:
        return Rotation.from_euler("Z", yaw[:, None], degrees=True)
    az = np.arange(directions) * 2 * np.pi / directions
    rots = []
    for a in az:
        axis = np.array([np.cos(a), np.sin(a), 0.0]) * np.radians(tilt_deg)
        t = Rotation.from_rotvec(axis)
        rots.append(Rotation.from_euler("Z", yaw[:, None], degrees=True) * t)
    return Rotation.concatenate(rots)


@functools.lru_cache(maxsize=8)
def _inverse_attitudes(tilt_deg: float):
    """NED-to-body rotations of :func:`test_attitudes` and gravity in body axes (the same every fit)."""
    inv = test_attitudes(tilt_deg).inv()
    down = inv.apply([0.0, 0.0, 1.0])
    down.flags.writeable = False
    return inv, down


def _wrap(d):
    return (d + 180.0) % 360.0 - 180.0


def _test_readings(p: np.ndarray, spec: Spec, tilt_deg: float):
    """Raw readings that the fitted calibration turns into a unit field at the fitted dip.

    Returns ``(b, M, down, raw)`` over :func:`test_attitudes` at ``tilt_deg``.
    """
    b, m, mu = unpack(p, spec)
    dip = np.arcsin(np.clip(mu, -1.0, 1.0))
    f = np.array([np.cos(dip), 0.0, np.sin(dip)])
    inv, down = _inverse_attitudes(float(tilt_deg))
    raw = inv.apply(f) @ np.linalg.inv(m).T + b
    return b, m, down, raw


def heading_sensitivity(p: np.ndarray, spec: Spec, tilt_deg: float) -> np.ndarray:
    """Derivative of the heading (degrees) with respect to each parameter.

    The raw readings are synthesised from the fitted calibration itself (the
    field of unit strength and the fitted dip), so the derivative is that of
    the heading error a parameter error would cause.

    Returns
    -------
    numpy.ndarray, shape (n_attitudes, n_params)
    """
    return heading_sensitivities(p, spec, (tilt_deg,))[0]


def heading_sensitivities(p: np.ndarray, spec: Spec, tilts_deg) -> list:
    """:func:`heading_sensitivity` at each of the tilts ``tilts_deg`` (degrees); the perturbed
    calibrations are unpacked once for all of them."""
    p = np.asarray(p, float)
    # Central differences as :func:`central_difference` (steps 1e-6 max(1, |p_j|), the last
    # parameter's column 0), with every perturbed calibration's headings in one kernel call.
    k = len(p) - 1
    steps = [1e-6 * max(1.0, abs(p[j])) for j in range(k)]
    perturbed = []
    for j, h in enumerate(steps):
        for sign in (1.0, -1.0):
            q = p.copy()
            q[j] += sign * h
            b, m, _ = unpack(q, spec)
            perturbed.append((b, m.T))
    outs = []
    for tilt_deg in tilts_deg:
        _, _, down, raw = _test_readings(p, spec, tilt_deg)
        out = np.zeros((len(down), len(p)))
        outs.append(out)
        if not k:
            continue
        cal = [(raw - b) @ mt for b, mt in perturbed]
        hd = heading_deg(np.tile(down, (2 * k, 1)), np.concatenate(cal)).reshape(2 * k, len(down))
        for j, h in enumerate(steps):
            out[:, j] = _wrap(hd[2 * j] - hd[2 * j + 1]) / (2 * h)
    return outs


def expected_heading_error(p: np.ndarray, spec: Spec, cov: np.ndarray, tilt_deg: float,
                           sensitivity: np.ndarray | None = None) -> float:
    """RMS heading error (degrees) that the parameter uncertainty alone causes.

    Parameters
    ----------
    p : numpy.ndarray
        Fitted parameters.
    spec : Spec
    cov : numpy.ndarray, shape (P, P)
        Their covariance.
    tilt_deg : float
        Tilt of the test attitudes, degrees (0 = level).
    sensitivity : numpy.ndarray, optional
        ``heading_sensitivity(p, spec, tilt_deg)`` where it was computed already (degrees per unit of
        each parameter).
    """
    j = heading_sensitivity(p, spec, tilt_deg) if sensitivity is None else sensitivity
    var = np.einsum("ij,jk,ik->i", j, cov, j)
    return float(np.sqrt(max(np.mean(var), 0.0)))


def noise_heading_error(sigma_rel: float, mu: float) -> float:
    """Per-sample heading noise (degrees) from field noise ``sigma_rel`` (relative to the field).

    Noise across the horizontal field ``H = F cos(dip)`` turns the heading by
    ``noise / H`` radians.
    """
    c = np.sqrt(max(1.0 - mu * mu, 1e-12))
    return float(np.degrees(sigma_rel / c))


def z_offset_sensitivity(p: np.ndarray, spec: Spec, tilt_deg: float = 30.0, dz_g: float = 0.01) -> float:
    """RMS heading change (degrees) at ``tilt_deg`` for a level-frame z offset error of ``dz_g`` Gauss."""
    b, m, down, raw = _test_readings(p, spec, tilt_deg)
    up = spec.level if spec.level is not None else np.eye(3)
    shift = up.T @ np.array([0.0, 0.0, dz_g])
    h0 = heading_deg(down, (raw - b) @ m.T)
    h1 = heading_deg(down, (raw - b - shift) @ m.T)
    return float(np.sqrt(np.mean(_wrap(h1 - h0) ** 2)))


def stored_fit(fit) -> dict:
    """What :func:`expected_heading_error` needs of a fit, JSON-ready (the calibration file's ``fit_parameters``).

    Parameters
    ----------
    fit : ecompass.fit.geometric.GeometricFit

    Returns
    -------
    dict
        ``p`` (parameters), ``cov`` (their covariance, before the inflation), ``sigma1`` (the
        field-length residual's noise, the fit's rejection scale) and ``spec``.
    """
    s = fit.spec
    return {"p": [float(x) for x in fit.p], "cov": np.asarray(fit.cov, float).tolist(),
            "sigma1": float(fit.sigma1),
            "spec": {"model": s.model, "align": bool(s.align),
                     "level": None if s.level is None else np.asarray(s.level, float).tolist(),
                     "bz": None if s.bz is None else float(s.bz), "soft2d": bool(s.soft2d)}}


@dataclass
class StoredFit:
    """A fit read back from a calibration file: parameters, covariance, spec and ``sigma1`` (None if not stored)."""

    p: np.ndarray
    spec: Spec
    cov: np.ndarray
    sigma1: float | None = None


def fit_from_stored(d: dict | None) -> StoredFit | None:
    """The inverse of :func:`stored_fit`; None when ``d`` is missing or not what it wrote."""
    try:
        s = d["spec"]
        spec = Spec(s["model"], bool(s["align"]), None if s["level"] is None else np.asarray(s["level"], float),
                    None if s["bz"] is None else float(s["bz"]), bool(s["soft2d"]))
        p, cov = np.asarray(d["p"], float), np.asarray(d["cov"], float)
    except (KeyError, TypeError, ValueError):
        return None
    if cov.shape != (p.size, p.size) or not np.all(np.isfinite(cov)):
        return None
    s1 = d.get("sigma1")
    return StoredFit(p, spec, cov, float(s1) if isinstance(s1, (int, float)) and s1 > 0 else None)
