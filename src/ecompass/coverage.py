"""Orientation coverage: how much of the sphere of field directions the data visit.

The sphere is cut into 100 regions of equal area (MotionCal's measure of
"gaps"): ten latitude bands holding 1, 6, 12, 15, 16, 16, 15, 12, 6 and 1
regions, each band's height in z set so that every region has the same area
(on a sphere, area is proportional to the z extent).
"""
from __future__ import annotations

import numpy as np

BANDS = (1, 6, 12, 15, 16, 16, 15, 12, 6, 1)
N_REGIONS = sum(BANDS)
_CUM = np.concatenate([[0], np.cumsum(BANDS)])
#: Upper z of each band, from the north pole down.
_Z_EDGES = 1.0 - 2.0 * _CUM / N_REGIONS


def region_index(directions: np.ndarray) -> np.ndarray:
    """Equal-area region (0..99) of each direction; -1 for zero or non-finite rows.

    Parameters
    ----------
    directions : numpy.ndarray, shape (N, 3)
        Vectors of any length (for example hard-iron-corrected field, Gauss).
    """
    v = np.asarray(directions, float)
    n = np.linalg.norm(v, axis=1)
    ok = np.isfinite(n) & (n > 0)
    out = np.full(len(v), -1, dtype=int)
    u = v[ok] / n[ok, None]
    z = np.clip(u[:, 2], -1.0, 1.0)
    band = np.clip(np.searchsorted(-_Z_EDGES[1:-1], -z, side="right"), 0, len(BANDS) - 1)
    lon = np.mod(np.arctan2(u[:, 1], u[:, 0]), 2 * np.pi)
    counts = np.asarray(BANDS)[band]
    sector = np.minimum((lon / (2 * np.pi) * counts).astype(int), counts - 1)
    out[ok] = _CUM[band] + sector
    return out


def coverage_pct(directions: np.ndarray, min_count: int = 1) -> float:
    """Percentage of the 100 equal-area regions holding at least ``min_count`` samples."""
    idx = region_index(directions)
    idx = idx[idx >= 0]
    if idx.size == 0:
        return 0.0
    counts = np.bincount(idx, minlength=N_REGIONS)
    return float(100.0 * np.count_nonzero(counts >= min_count) / N_REGIONS)


def azimuth_coverage_deg(hx: np.ndarray, hy: np.ndarray, bins: int = 72) -> float:
    """Degrees of horizontal-field azimuth visited (5-degree bins by default).

    Parameters
    ----------
    hx, hy : numpy.ndarray, shape (N,)
        Horizontal field components (tilt-compensated, offset removed), Gauss.
    """
    a = np.mod(np.arctan2(hy, hx), 2 * np.pi)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return 0.0
    # Bins visited: bincount, not np.unique (which imports numpy.ma: 15 ms of inspect's start-up).
    hit = np.count_nonzero(np.bincount((a / (2 * np.pi) * bins).astype(int) % bins, minlength=bins))
    return float(360.0 * hit / bins)


#: Samples the heading coverage is counted on (evenly thinned beyond this, so every command that
#: prints it counts the same samples of the same data).
HEADING_COVERAGE_SAMPLES = 50000


def angle_coverage_deg(angles_rad: np.ndarray, bins: int = 72) -> float:
    """Degrees of a circle (5-degree bins) visited by ``angles_rad``.

    A bin counts when it holds at least 0.1 % of the samples (and at least
    two), so a few samples swung out by a jolt do not count as coverage.
    """
    a = np.mod(angles_rad[np.isfinite(angles_rad)], 2 * np.pi)
    if a.size == 0:
        return 0.0
    counts = np.bincount((a / (2 * np.pi) * bins).astype(int) % bins, minlength=bins)
    need = max(2, int(np.ceil(0.001 * a.size)))
    return float(360.0 * np.count_nonzero(counts >= need) / bins)


def heading_coverage(down: np.ndarray, fields, static: np.ndarray | None = None) -> tuple[float, str, list]:
    """The heading coverage every command prints: one definition.

    Degrees of azimuth swept by the tilt-compensated horizontal field
    (:func:`angle_coverage_deg`, 5-degree bins), on the quasi-static samples
    (all samples when fewer than 10 are), thinned evenly to at most
    :data:`HEADING_COVERAGE_SAMPLES`; the largest over ``fields`` (the raw
    field and the best calibration available: a hard-iron offset larger than
    the horizontal field hides the turns in the raw readings).

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    fields : list of numpy.ndarray, shape (N, 3)
        Field estimates (raw, calibrated), Gauss, body axes.
    static : numpy.ndarray of bool, shape (N,), optional
        Quasi-static rows.

    Returns
    -------
    degrees : float
    counted : str
        What was counted, for example ``"6557 quasi-static samples"``.
    each : list of float
        The degrees of each field.
    """
    from .heading import horizontal_axes, horizontal_field

    down = np.asarray(down, float)
    rows = np.arange(len(down))
    used_static = static is not None and np.count_nonzero(static) >= 10
    if used_static:
        rows = rows[np.asarray(static, bool)]
    counted = f"{len(rows)} quasi-static samples" if used_static else f"all {len(rows)} samples"
    rows = rows[::max(1, len(rows) // HEADING_COVERAGE_SAMPLES)]
    each = []
    d = down.take(rows, axis=0)          # take: a fancy-indexed (N, 3) copy costs ten times as much
    frame = horizontal_axes(d)           # the same gravity for every field
    for m in fields:
        h = horizontal_field(d, np.asarray(m, float).take(rows, axis=0), frame)
        each.append(angle_coverage_deg(np.arctan2(h[:, 1], h[:, 0])))
    return max(each, default=0.0), counted, each
