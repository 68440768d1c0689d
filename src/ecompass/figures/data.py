"""The numbers behind the figures: plain numpy functions, no plotting library.

Shared by the calibration and heading reports and the live browser view.
Field vectors are in Gauss, body axes; angles in degrees; times in seconds.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..coverage import BANDS, N_REGIONS, _CUM, _Z_EDGES, region_index

#: Colour of samples rejected as disturbed.
REJECTED_COLOUR = "#d62728"
#: Colour of usable samples outside every segment (transitions between two distortion states).
BETWEEN_COLOUR = "#9e9e9e"
#: One colour per distortion segment (segment 1 first); red is kept for rejected samples.
SEGMENT_COLOURS = ("#1f77b4", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22")
#: Colour of the fitted ellipsoid / the calibrated sphere, and of empty coverage regions.
FIT_COLOUR = "#444444"
EMPTY_COLOUR = "#f4a6a6"

#: Sample classes, in drawing order.
USED, OTHER_SEGMENT, BETWEEN, REJECTED = "used", "other-segment", "between", "rejected"
CLASSES = (USED, OTHER_SEGMENT, BETWEEN, REJECTED)


def segment_colour(k: int) -> str:
    """Colour of segment ``k`` (1-based)."""
    return SEGMENT_COLOURS[(k - 1) % len(SEGMENT_COLOURS)]


@dataclass
class SampleClasses:
    """What happened to each sample of a calibration.

    Attributes
    ----------
    segment : numpy.ndarray of int, shape (N,)
        1-based distortion segment of each sample; 0 for samples in no
        segment (transitions) and for unusable rows.
    used : numpy.ndarray of bool, shape (N,)
        Samples the calibration was fitted on (inliers and rejected).
    rejected : numpy.ndarray of bool, shape (N,)
        Fitted-on samples rejected as disturbed.
    usable : numpy.ndarray of bool, shape (N,)
        Rows with finite accelerometer and magnetometer values.
    """

    segment: np.ndarray
    used: np.ndarray
    rejected: np.ndarray
    usable: np.ndarray

    def label(self) -> np.ndarray:
        """Class of each sample (one of :data:`CLASSES`, or ``""`` for unusable rows)."""
        out = np.full(len(self.used), "", dtype=object)
        out[self.usable & (self.segment > 0)] = OTHER_SEGMENT
        out[self.usable & (self.segment == 0)] = BETWEEN
        out[self.used] = USED
        out[self.rejected] = REJECTED
        return out


def classify(n: int, usable: np.ndarray, segments, used_rows, rejected_rows) -> SampleClasses:
    """Classes of ``n`` samples from a calibration's rows.

    Parameters
    ----------
    n : int
        Number of rows.
    usable : numpy.ndarray of bool, shape (n,)
        Finite rows (:func:`ecompass.fit.valid_rows`).
    segments : list of (int, int)
        ``[start, stop)`` of each distortion segment, as indices into the
        *usable* rows (as :func:`ecompass.segments.detect_segments` returns).
    used_rows : array_like of int
        Rows (into all ``n``) the calibration was fitted on.
    rejected_rows : array_like of int
        Rows (into all ``n``) rejected as disturbed.
    """
    usable = np.asarray(usable, bool)
    idx = np.flatnonzero(usable)
    seg = np.zeros(n, int)
    for k, (a, b) in enumerate(segments, start=1):
        seg[idx[a:b]] = k
    used = np.zeros(n, bool)
    used[np.asarray(used_rows, int)] = True
    rej = np.zeros(n, bool)
    rej[np.asarray(rejected_rows, int)] = True
    return SampleClasses(seg, used, rej & used, usable)


@dataclass
class PointGroup:
    """Samples drawn in one colour with one legend label."""

    key: str
    label: str
    colour: str
    index: np.ndarray


def point_groups(classes: SampleClasses) -> list:
    """Groups of sample indices for the sphere views, each with its label and colour.

    Used samples are drawn in their segment's colour, samples of a segment the
    calibration was not fitted on in that segment's colour (labelled "not
    used"), transitions in grey, rejected samples in red.
    """
    out = []
    lab = classes.label()
    nseg = int(classes.segment.max(initial=0))
    for k in range(1, max(nseg, 1) + 1):
        sel = np.flatnonzero((lab == USED) & ((classes.segment == k) | (nseg == 0)))
        if sel.size:
            out.append(PointGroup(f"used-{k}", f"segment {k}: calibrated on" if nseg > 1 else "calibrated on",
                                  segment_colour(k), sel))
    for k in range(1, nseg + 1):
        sel = np.flatnonzero((lab == OTHER_SEGMENT) & (classes.segment == k))
        if sel.size:
            out.append(PointGroup(f"other-{k}", f"segment {k}: not calibrated on", segment_colour(k), sel))
    sel = np.flatnonzero(lab == BETWEEN)
    if sel.size:
        out.append(PointGroup(BETWEEN, "between segments", BETWEEN_COLOUR, sel))
    sel = np.flatnonzero(lab == REJECTED)
    if sel.size:
        out.append(PointGroup(REJECTED, "rejected as disturbed", REJECTED_COLOUR, sel))
    return out


def thin(index: np.ndarray, max_points: int) -> np.ndarray:
    """At most ``max_points`` of ``index``, evenly spaced (a browser draws ~10^4 points smoothly)."""
    index = np.asarray(index)
    if index.size <= max_points:
        return index
    return index[np.linspace(0, index.size - 1, max_points).round().astype(int)]


def unit_sphere_grid(n: int = 24):
    """Unit vectors on a latitude-longitude grid: ``(u, v, w)`` each of shape (n + 1, 2 n + 1)."""
    lat = np.linspace(-np.pi / 2, np.pi / 2, n + 1)[:, None]
    lon = np.linspace(-np.pi, np.pi, 2 * n + 1)[None, :]
    return np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat) * np.ones_like(lon)


def ellipsoid_mesh(offset, matrix, radius: float, n: int = 24):
    """The surface the calibration maps onto the sphere of ``radius``: raw readings with ``|M (m - b)| = radius``.

    Parameters
    ----------
    offset : array_like, shape (3,)
        Hard iron ``b``, Gauss.
    matrix : array_like, shape (3, 3)
        ``M``, dimensionless.
    radius : float
        Field strength, Gauss.
    n : int
        Grid resolution (latitude steps).

    Returns
    -------
    x, y, z : numpy.ndarray, shape (n + 1, 2 n + 1)
        Raw-reading coordinates, Gauss.
    """
    u, v, w = unit_sphere_grid(n)
    pts = np.stack([u, v, w], axis=-1) * radius
    raw = pts @ np.linalg.inv(np.asarray(matrix, float)).T + np.asarray(offset, float)
    return raw[..., 0], raw[..., 1], raw[..., 2]


def sphere_mesh(radius: float, n: int = 24):
    """A sphere of ``radius`` (Gauss) about the origin: ``x, y, z`` grids."""
    return ellipsoid_mesh(np.zeros(3), np.eye(3), radius, n)


@dataclass
class CoverageCell:
    """One of the 100 equal-area regions (:mod:`ecompass.coverage`).

    Attributes
    ----------
    index : int
        Region number 0..99, as :func:`ecompass.coverage.region_index`.
    z0, z1 : float
        z extent of the band on the unit sphere (z0 < z1).
    lon0, lon1 : float
        Longitude extent, degrees in [0, 360).
    count : int
        Samples in the region.
    """

    index: int
    z0: float
    z1: float
    lon0: float
    lon1: float
    count: int

    @property
    def empty(self) -> bool:
        return self.count == 0

    def centre(self) -> np.ndarray:
        """Unit vector at the middle of the region."""
        z = 0.5 * (self.z0 + self.z1)
        lon = np.radians(0.5 * (self.lon0 + self.lon1))
        r = np.sqrt(max(1.0 - z * z, 0.0))
        return np.array([r * np.cos(lon), r * np.sin(lon), z])


def coverage_cells(directions: np.ndarray) -> list:
    """The 100 equal-area regions with the count of ``directions`` in each.

    Parameters
    ----------
    directions : numpy.ndarray, shape (N, 3)
        Field directions, any length (calibrated field, Gauss); non-finite
        rows are ignored.

    Returns
    -------
    list of CoverageCell
        In region order; ``[c for c in cells if c.empty]`` are the regions
        still to visit.
    """
    idx = region_index(np.asarray(directions, float))
    counts = np.bincount(idx[idx >= 0], minlength=N_REGIONS)
    cells = []
    for band, k in enumerate(BANDS):
        z1, z0 = _Z_EDGES[band], _Z_EDGES[band + 1]
        for s in range(k):
            i = int(_CUM[band] + s)
            cells.append(CoverageCell(i, float(z0), float(z1), 360.0 * s / k, 360.0 * (s + 1) / k,
                                      int(counts[i])))
    return cells


def cells_mesh(cells, radius: float = 1.0, steps: int = 4):
    """Triangles covering the given cells on a sphere of ``radius`` (for shading empty regions in 3-D).

    Returns
    -------
    vertices : numpy.ndarray, shape (V, 3)
    faces : numpy.ndarray of int, shape (F, 3)
        0-based vertex indices.
    """
    verts, faces = [], []
    for c in cells:
        zs = np.linspace(c.z0, c.z1, steps + 1)
        lons = np.radians(np.linspace(c.lon0, c.lon1, steps + 1))
        base = len(verts)
        for z in zs:
            r = np.sqrt(max(1.0 - z * z, 0.0))
            for lo in lons:
                verts.append((radius * r * np.cos(lo), radius * r * np.sin(lo), radius * z))
        w = steps + 1
        for a in range(steps):
            for b in range(steps):
                p = base + a * w + b
                faces.append((p, p + 1, p + w))
                faces.append((p + 1, p + w + 1, p + w))
    return np.asarray(verts, float).reshape(-1, 3), np.asarray(faces, int).reshape(-1, 3)


def direction_name(u: np.ndarray) -> str:
    """Body axis nearest a unit vector, e.g. ``"+z"``."""
    k = int(np.argmax(np.abs(u)))
    return ("+" if u[k] >= 0 else "-") + "xyz"[k]


def spans(t: np.ndarray, mask: np.ndarray) -> list:
    """Time intervals ``(t0, t1)`` over which ``mask`` is true (runs of consecutive samples).

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds, increasing.
    mask : numpy.ndarray of bool, shape (N,)
    """
    m = np.asarray(mask, bool).astype(np.int8)
    if m.size == 0:
        return []
    d = np.diff(np.concatenate([[0], m, [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    t = np.asarray(t, float)
    return [(float(t[a]), float(t[b])) for a, b in zip(starts, stops)]


def segment_boundaries(segments) -> list:
    """Times (s) where one segment ends or the next starts, sorted, without duplicates.

    Parameters
    ----------
    segments : list of dict or ecompass.segments.Segment
        With ``t_start`` and ``t_end`` (seconds).
    """
    if len(segments) <= 1:
        return []
    out = set()
    for i, s in enumerate(segments):
        ts, te = (s["t_start"], s["t_end"]) if isinstance(s, dict) else (s.t_start, s.t_end)
        if i > 0:
            out.add(float(ts))
        if i < len(segments) - 1:
            out.add(float(te))
    return sorted(out)


def magnitude(mag: np.ndarray) -> np.ndarray:
    """``|m|`` per row (same units as ``mag``)."""
    return np.linalg.norm(np.asarray(mag, float), axis=1)


def relative_residual_pct(mag_cal: np.ndarray, field_strength: float) -> np.ndarray:
    """``(|m_cal| - F) / F`` per row, percent."""
    return 100.0 * (magnitude(mag_cal) / field_strength - 1.0)


def histogram(values: np.ndarray, bins: int = 60, range_=None):
    """Bin centres, counts and bin width of the finite ``values``."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return np.zeros(0), np.zeros(0), 1.0
    counts, edges = np.histogram(v, bins=bins, range=range_)
    return 0.5 * (edges[1:] + edges[:-1]), counts.astype(float), float(edges[1] - edges[0])


def level_xy(down: np.ndarray, mag: np.ndarray, level=None):
    """The field's x and y in the mean level frame (Gauss): the note's "my against mx" for level data.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    mag : numpy.ndarray, shape (N, 3)
        Field, body axes, Gauss.
    level : numpy.ndarray, shape (3, 3), optional
        Body to level rotation (default :func:`ecompass.fit.planar.level_rotation` of ``down``).
    """
    from ..fit.planar import level_rotation

    ok = np.all(np.isfinite(down), axis=1)
    u = level_rotation(down[ok]) if level is None else np.asarray(level, float)
    v = np.asarray(mag, float) @ u.T
    return v[:, 0], v[:, 1]


#: Tilts (degrees) at which the expected heading error is drawn.
TILTS_DEG = tuple(range(0, 61, 5))


def heading_error_vs_tilt(fit, inflation: float = 1.0, tilts_deg=TILTS_DEG):
    """Expected heading error (degrees RMS) from the parameter uncertainty, against tilt.

    The same propagation as the report's level and 30-degree numbers
    (:func:`ecompass.fit.uncertainty.expected_heading_error`), at more tilts.

    Parameters
    ----------
    fit : ecompass.fit.geometric.GeometricFit
    inflation : float
        Covariance inflation for correlated samples (the calibration's ``inflation``).
    tilts_deg : sequence of float
        Degrees.

    Returns
    -------
    tilts, errors : numpy.ndarray
        Degrees, degrees.
    """
    from ..fit.uncertainty import expected_heading_error

    cov = fit.cov * inflation
    t = np.asarray(tilts_deg, float)
    return t, np.array([expected_heading_error(fit.p, fit.spec, cov, float(x)) for x in t])
