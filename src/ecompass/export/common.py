"""Shared pieces of the exporters: units, axes, the symmetric part, number formatting.

Every exporter starts from an ecompass calibration ``m = M (raw - b)`` in
body axes and Gauss, and re-expresses it in a target's own equation, units
and axes. The helpers here do the parts all targets share, and word what a
target loses when it cannot represent the calibration.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..calfile import Calibration
from ..conventions import TO_GAUSS, MagUnits, parse_axes
from ..errors import UserError

#: Tolerance below which a matrix counts as symmetric (relative Frobenius norm).
SYMMETRIC_RTOL = 1e-12
AXES = ("body", "sensor")
FULL_MATRIX_TARGETS = "c-header, fusion, matlab, nxp or json"


@dataclass
class Export:
    """An exported calibration.

    Attributes
    ----------
    target : str
        Target name (for example ``"px4-params"``).
    text : str
        What ``ecompass export`` writes.
    numbers : dict
        The exported values by the target's own names, in its units.
    units : str
        Magnetometer units of the numbers (a :class:`~ecompass.conventions.MagUnits` value).
    axes : str
        ``"body"`` (ecompass's body axes) or ``"sensor"`` (the file's own
        magnetometer axes, before the calibration's ``mag_axes`` map).
    axes_map : numpy.ndarray, shape (3, 3)
        ``P`` with ``body = P @ target_axes`` (identity for ``"body"``).
    warnings : list of str
        What the target cannot represent and what is lost.
    notes : list of str
        What to check when loading the numbers (not losses).
    """

    target: str
    text: str
    numbers: dict
    units: str
    axes: str
    axes_map: np.ndarray
    warnings: list = field(default_factory=list)
    notes: list = field(default_factory=list)


def gauss_per_unit(units: str) -> float:
    """Gauss in one unit of ``units`` (``"ut"`` -> 0.01)."""
    return TO_GAUSS[MagUnits(units)]


def check_units(target: str, units: str | None, fixed: str | None, default: str) -> str:
    """Resolve the ``--units`` option for a target.

    Parameters
    ----------
    target : str
    units : str or None
        Requested units; ``None`` takes ``default``.
    fixed : str or None
        The only units the target accepts, if any.
    default : str
        Units when none are requested.
    """
    if units is None:
        return fixed or default
    try:
        units = MagUnits(str(units).lower()).value
    except ValueError:
        raise UserError(f"--units {units!r}: use one of {'|'.join(u.value for u in MagUnits)}") from None
    if fixed and units != fixed:
        raise UserError(f"--units {units}: {target} values are always in {fixed}; drop --units")
    return units


def check_axes(axes: str | None, default: str) -> str:
    """Resolve the ``--axes`` option (``body`` or ``sensor``)."""
    if axes is None:
        return default
    if axes not in AXES:
        raise UserError(f"--axes {axes!r}: use body (ecompass's body axes) or sensor (the file's magnetometer axes)")
    return axes


def in_target_frame(cal: Calibration, units: str, axes: str):
    """The calibration in a target's units and axes.

    With ``body = P @ sensor`` (``P`` from the calibration's ``mag_axes``),
    ``M (P s - b) = P (P^T M P)(s - P^T b)``: in sensor axes the matrix is
    ``P^T M P`` and the offset ``P^T b``, and the corrected field comes out
    in sensor axes too. Units scale the offset only; ``M`` is dimensionless.

    Parameters
    ----------
    cal : Calibration
        ``m = M (raw - b)``, body axes, Gauss.
    units : str
        Target magnetometer units.
    axes : {"body", "sensor"}

    Returns
    -------
    offset : numpy.ndarray, shape (3,)
        In ``units`` and the target axes.
    matrix : numpy.ndarray, shape (3, 3)
    p : numpy.ndarray, shape (3, 3)
        ``body = p @ target_axes``.
    """
    p = parse_axes(cal.conventions.mag_axes, "mag_axes") if axes == "sensor" else np.eye(3)
    offset = p.T @ np.asarray(cal.offset, float) / gauss_per_unit(units)
    matrix = p.T @ np.asarray(cal.matrix, float) @ p
    return offset, matrix, p


def axes_note(cal: Calibration, target: str, axes: str, where: str) -> list:
    """A note saying which axes the numbers are in, when that is not obvious."""
    if cal.conventions.mag_axes.replace(" ", "") in ("x,y,z", "+x,+y,+z"):
        return []
    if axes == "sensor":
        return [f"{target}: values are in the magnetometer's own axes (the file columns before "
                f"--mag-axes {cal.conventions.mag_axes}), because {where}; use --axes body for body axes"]
    return [f"{target}: values are in body axes (after --mag-axes {cal.conventions.mag_axes}); "
            f"{where}; use --axes sensor for the magnetometer's own axes"]


def field_ut(cal: Calibration, target: str, warnings: list) -> float:
    """The calibration's field strength in uT for targets that store it (0, with a warning, if unknown)."""
    b = cal.field_strength * 100.0  # Gauss -> uT
    if not np.isfinite(b):
        warnings.append(f"{target}: the calibration has no field strength; B is written as 0")
        return 0.0
    return float(b)


def is_symmetric(m: np.ndarray) -> bool:
    m = np.asarray(m, float)
    return float(np.linalg.norm(m - m.T)) <= SYMMETRIC_RTOL * max(float(np.linalg.norm(m)), 1e-300)


def polar(m: np.ndarray):
    """Left polar decomposition ``M = R S``: ``R`` orthogonal, ``S`` symmetric positive definite.

    ``S = sqrt(M^T M)`` keeps every field magnitude ``|M v| = |S v|``; ``R``
    is the rotation applied after it (an alignment between magnetometer and
    body axes).
    """
    m = np.asarray(m, float)
    w, v = np.linalg.eigh(m.T @ m)
    s = (v * np.sqrt(np.clip(w, 0.0, None))) @ v.T
    r = m @ np.linalg.inv(s)
    return r, 0.5 * (s + s.T)


def rotation_angle_deg(r: np.ndarray) -> float:
    """Angle of an orthogonal matrix's rotation, degrees."""
    c = (float(np.trace(r)) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def symmetric_matrix(target: str, m: np.ndarray, why: str):
    """The symmetric matrix a symmetric-only target can take, and what is lost.

    Parameters
    ----------
    target : str
    m : numpy.ndarray, shape (3, 3)
        The calibration matrix (in the target's axes).
    why : str
        Why the target is symmetric-only (its parameter layout).

    Returns
    -------
    s : numpy.ndarray, shape (3, 3)
        ``m`` itself (symmetrised exactly) when it is symmetric, else the
        symmetric factor ``S`` of ``m = R S``.
    warnings : list of str
    """
    m = np.asarray(m, float)
    if is_symmetric(m):
        return 0.5 * (m + m.T), []
    r, s = polar(m)
    angle = rotation_angle_deg(r)
    return s, [
        f"{target}: the calibration matrix is not symmetric: it includes a {angle:.3g} deg rotation "
        f"(magnetometer-to-body alignment) that {target} cannot represent ({why}). Exported the "
        f"symmetric factor S of M = R S: field magnitudes are kept, but field directions turn by "
        f"{angle:.3g} deg, so headings can be off by up to about {angle:.3g} deg. "
        f"Targets that take the full matrix: {FULL_MATRIX_TARGETS}"]


def num(x: float) -> str:
    """A float written so that reading it back gives the same float64."""
    return repr(float(x))


def c_float(x: float) -> str:
    """A C float literal with full precision (the compiler rounds it to float)."""
    s = repr(float(x))
    if "e" not in s and "." not in s:
        s += ".0"
    return s + "f"


def header_lines(cal: Calibration, comment: str, target: str, equation: str, units: str, axes: str) -> list:
    """Provenance lines common to every text export, each starting with ``comment``."""
    c = cal.conventions
    return [
        f"{comment} ecompass calibration exported for {target}",
        f"{comment} equation: {equation}",
        f"{comment} magnetometer units: {units}; axes: {axes}"
        + (f" (file columns mapped with mag_axes {c.mag_axes})" if axes == "body" and c.mag_axes != "x,y,z" else ""),
        f"{comment} source: model {cal.model}, {cal.samples} samples, residual {cal.residual_pct:.3g} %, "
        f"field strength {cal.field_strength:.6g} G, created {cal.created or 'unknown'} by {cal.tool or 'ecompass'}",
    ]


#: A decimal number as the exporters write it (C float suffixes are left out).
NUMBER_RE = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def floats_in(text: str) -> list:
    """Every number in ``text``, in order (``1.5e-05f`` reads as 1.5e-05)."""
    import re

    return [float(x) for x in re.findall(NUMBER_RE, text)]
