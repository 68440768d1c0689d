"""The motion still needed: one motion, in words, for each empty region of the coverage sphere.

An empty region is a connected group of empty cells of the 100 equal-area
cells of :mod:`ecompass.coverage` (cells touch along an edge; the cells of a
band wrap around in longitude). The same words go on the report's coverage
figure, into the text report and into the live view's guidance.

How a motion is found. Holding the body at one attitude (roll, pitch) and
turning it a full circle about the vertical sweeps the calibrated field
through a circle of body directions: those at the angle ``90 deg - dip``
from the gravity direction. Attitudes are tried in 15-degree steps of roll
and pitch; a region's cell counts as reached by an attitude when the
circle passes within :data:`REACH_DEG` of the cell's centre (the width of a
hand-held sweep). Of the attitudes whose sweep enters the region, the one
reaching the most of its cells is named (a large region: the sweep centred
on it), near-ties going to the simplest motion (one angle, least tilt, a
body axis straight up); when one turn enters fewer than half of a large
region's cells the words say so. The headings at which the circle crosses the region
say whether a full circle is needed or only a turn through some headings
(magnetic, which the sensor itself shows).

Roll and pitch are named as in a z-down body frame (x forward, y right):
"roll right" is the right side down, "nose up" is +x up; axis names are the
data's own body axes (a z-up frame's axes are named as they are in it).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .coverage import BANDS, N_REGIONS, _CUM, _Z_EDGES, region_index

#: Attitudes are tried, and named, in steps of this many degrees.
STEP_DEG = 15
#: A sweep reaches a cell whose centre is at most this far from the swept circle (degrees).
REACH_DEG = 15.0
#: Dip used when none is known (degrees): a mid-latitude field.
DEFAULT_DIP_DEG = 60.0
#: Regions of at least this many cells are swept around their centre (smaller ones: the simplest sweep).
LARGE_REGION = 8
#: Headings tried along a sweep (degrees apart).
HEADING_STEP_DEG = 5
COMPASS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
#: z-up (FLU) body axes from z-down (FRD) ones and back: the same diagonal.
_FLIP = np.array([1.0, -1.0, -1.0])


@dataclass
class MotionNeeded:
    """The motion that fills one empty region.

    Attributes
    ----------
    number : int
        1-based, largest region first (the label on the coverage figure).
    cells : numpy.ndarray of int
        The region's cells (0..99, as :func:`ecompass.coverage.region_index`).
    centre : numpy.ndarray, shape (3,)
        Unit field direction at the region's centre, the data's body axes.
    roll_deg, pitch_deg : float
        The attitude to hold (z-down sense: + right side down, + nose up), degrees.
    up_axis : str
        The data's body axis nearest straight up at that attitude, e.g. ``"-y"``.
    turn : str
        ``"a full circle"`` or the magnetic headings to turn through.
    reached : int
        Cells of the region that the sweep enters.
    text : str
        The motion in words.
    """

    number: int
    cells: np.ndarray
    centre: np.ndarray
    roll_deg: float
    pitch_deg: float
    up_axis: str
    turn: str
    reached: int
    text: str

    def to_dict(self) -> dict:
        """JSON-ready (the calibration file's ``quality["motion_needed"]``)."""
        return {"region": self.number, "cells": [int(c) for c in self.cells],
                "field_direction": [round(float(x), 4) for x in self.centre], "roll_deg": self.roll_deg,
                "pitch_deg": self.pitch_deg, "up_axis": self.up_axis, "turn": self.turn,
                "cells_reached": self.reached, "text": self.text, "label": self.label()}

    def label(self) -> str:
        """``"region 1 (12 cells, field near -y): <text>"``, as the report prints it."""
        n = self.cells.size
        return (f"region {self.number} ({n} empty cell{'s' if n > 1 else ''}, field direction near "
                f"{axis_name(self.centre)}): {self.text}")


def axis_name(u: np.ndarray) -> str:
    """Body axis nearest a direction, e.g. ``"-y"``."""
    k = int(np.argmax(np.abs(u)))
    return ("+" if u[k] >= 0 else "-") + "xyz"[k]


@lru_cache(maxsize=1)
def neighbours() -> tuple:
    """Cells sharing an edge with each cell: a tuple of 100 tuples of cell numbers."""
    out = [set() for _ in range(N_REGIONS)]
    for b, k in enumerate(BANDS):
        for s in range(k):
            i = _CUM[b] + s
            if k > 1:                                   # along the band, wrapping around
                out[i].add(int(_CUM[b] + (s + 1) % k))
                out[i].add(int(_CUM[b] + (s - 1) % k))
            if b + 1 < len(BANDS):                      # across to the next band: longitudes overlap
                k2 = BANDS[b + 1]
                for s2 in range(k2):
                    if min((s + 1) / k, (s2 + 1) / k2) - max(s / k, s2 / k2) > 1e-9:
                        j = _CUM[b + 1] + s2
                        out[i].add(int(j))
                        out[int(j)].add(int(i))
    return tuple(tuple(sorted(n)) for n in out)


def empty_regions(occupied: np.ndarray) -> list:
    """Connected groups of empty cells, largest first (then by lowest cell number).

    Parameters
    ----------
    occupied : numpy.ndarray of bool, shape (100,)
        Cells holding at least one sample.

    Returns
    -------
    list of numpy.ndarray of int
    """
    occ = np.asarray(occupied, bool)
    nb, seen, groups = neighbours(), np.zeros(N_REGIONS, bool), []
    for start in np.flatnonzero(~occ):
        if seen[start]:
            continue
        seen[start] = True
        stack, group = [int(start)], []
        while stack:
            i = stack.pop()
            group.append(i)
            for j in nb[i]:
                if not occ[j] and not seen[j]:
                    seen[j] = True
                    stack.append(j)
        groups.append(np.array(sorted(group)))
    return sorted(groups, key=lambda g: (-g.size, g[0]))


@lru_cache(maxsize=1)
def cell_centres() -> np.ndarray:
    """Unit centre direction of each cell, shape (100, 3) (middle of its z and longitude ranges)."""
    out = np.empty((N_REGIONS, 3))
    for b, k in enumerate(BANDS):
        z = 0.5 * (_Z_EDGES[b] + _Z_EDGES[b + 1])
        lon = (np.arange(k) + 0.5) / k * 2 * np.pi
        s = np.sqrt(max(0.0, 1 - z * z))
        out[_CUM[b]:_CUM[b + 1]] = np.column_stack([s * np.cos(lon), s * np.sin(lon), np.full(k, z)])
    return out


@lru_cache(maxsize=1)
def _attitudes():
    """Roll and pitch (degrees) on the 15-degree grid and the gravity direction (FRD) of each."""
    rolls = np.arange(-180 + STEP_DEG, 181, STEP_DEG, dtype=float)
    pitches = np.arange(-90, 91, STEP_DEG, dtype=float)
    r, p = (a.ravel() for a in np.meshgrid(rolls, pitches))
    keep = (np.abs(p) < 90) | (r == 0)                  # pointing the nose straight up or down: no roll
    r, p = r[keep], p[keep]
    fr, fp = np.radians(r), np.radians(p)
    down = np.column_stack([-np.sin(fp), np.sin(fr) * np.cos(fp), np.cos(fr) * np.cos(fp)])
    return r, p, down


@lru_cache(maxsize=8)
def _sweeps(dip_deg: float):
    """Body field directions (FRD) along each attitude's full turn: shape (attitudes, headings, 3)."""
    r, p, _ = _attitudes()
    psi = np.radians(np.arange(0, 360, HEADING_STEP_DEG, dtype=float))
    inc = np.radians(dip_deg)
    f = np.array([np.cos(inc), 0.0, np.sin(inc)])       # north, east, down
    fr, fp = np.radians(r)[:, None], np.radians(p)[:, None]
    # earth field in a frame turned by the heading, then by pitch, then by roll (ZYX), body = R^T f
    n = f[0] * np.cos(psi)[None, :] + 0 * fr
    e = -f[0] * np.sin(psi)[None, :] + 0 * fr
    d = np.full_like(n, f[2])
    x1 = n * np.cos(fp) - d * np.sin(fp)
    z1 = n * np.sin(fp) + d * np.cos(fp)
    y2 = e * np.cos(fr) + z1 * np.sin(fr)
    z2 = -e * np.sin(fr) + z1 * np.cos(fr)
    return np.stack([x1, y2, z2], axis=-1)


#: A sweep direction this close (radians) to a cell's edge is in no cell: a sweep that only grazes an
#: edge (a 15-degree grid attitude often puts the field exactly on the equator) fills it by chance.
EDGE_RAD = 1e-7


def _inside_cells(v: np.ndarray) -> np.ndarray:
    """:func:`ecompass.coverage.region_index` of unit directions ``v`` (N, 3), or -1 for those on an edge."""
    idx = region_index(v)
    up = np.broadcast_to([0.0, 0.0, 1.0], v.shape)
    along = np.column_stack([-v[:, 1], v[:, 0], np.zeros(len(v))])
    for d in (up, along):
        for sign in (1.0, -1.0):
            w = v + sign * EDGE_RAD * d
            idx[region_index(w / np.linalg.norm(w, axis=1, keepdims=True)) != idx] = -1
    return idx


def _facing(psi_deg: float) -> str:
    return COMPASS[int((psi_deg % 360 + 22.5) // 45) % 8]


def _attitude_words(roll: float, pitch: float, up: str) -> str:
    if pitch == 90:
        return f"point the nose straight up (the {up} axis up)"
    if pitch == -90:
        return f"point the nose straight down (the {up} axis up)"
    if roll == 0 and pitch == 0:
        return f"hold it level (the {up} axis up)"
    if abs(roll) == 180 and pitch == 0:
        return f"turn it upside down (the {up} axis up)"
    parts = []
    if abs(roll) == 180:
        parts.append("turn it upside down")
    elif roll:
        parts.append(f"roll {abs(roll):.0f} deg {'right' if roll > 0 else 'left'}")
    if pitch:
        parts.append(f"pitch {abs(pitch):.0f} deg nose {'up' if pitch > 0 else 'down'}")
    words = ", ".join(parts)
    return words + (f" (the {up} axis up)" if up_exact(roll, pitch) else "")


def up_exact(roll: float, pitch: float) -> bool:
    """Whether that attitude points a body axis straight up."""
    return (roll % 90 == 0) and (pitch % 90 == 0)


def _turn_words(hits: np.ndarray) -> str:
    """``hits``: bool per heading step where the sweep is in the region."""
    k = hits.size
    if hits.sum() * HEADING_STEP_DEG >= 270:
        return "turn a full circle"
    # the shortest arc holding every hit: start after the longest run of misses
    h = np.concatenate([hits, hits])
    best, run, end = 0, 0, 0
    for i, v in enumerate(h):
        run = 0 if v else run + 1
        if run > best:
            best, end = run, i
    first = (end + 1) % k
    last = (first + k - best - 1) % k
    a, b = first * HEADING_STEP_DEG, last * HEADING_STEP_DEG
    if (k - best) * HEADING_STEP_DEG <= 45:
        return f"turn to face magnetic {_facing((a + (b - a) % 360 / 2))}"
    return f"turn slowly from facing magnetic {_facing(a)} to facing {_facing(b)} (clockwise)"


def motions_needed(occupied: np.ndarray, dip_deg: float = DEFAULT_DIP_DEG, frame: str = "z-down") -> list:
    """The motion that fills each empty region, largest region first.

    Parameters
    ----------
    occupied : numpy.ndarray of bool, shape (100,)
        Cells holding at least one sample (of the calibrated field, body axes).
    dip_deg : float
        Inclination of the field below the horizontal, degrees (the fitted dip);
        NaN or None: :data:`DEFAULT_DIP_DEG`.
    frame : {"z-down", "z-up"}
        The data's body frame (which way z points when level).

    Returns
    -------
    list of MotionNeeded
        Empty for a full sphere.
    """
    regions = empty_regions(occupied)
    if not regions:
        return []
    dip = DEFAULT_DIP_DEG if dip_deg is None or not np.isfinite(dip_deg) else float(dip_deg)
    flip = _FLIP if frame == "z-up" else np.ones(3)
    centres = cell_centres() * flip                      # in FRD
    r, p, down = _attitudes()
    target = np.radians(90.0 - dip)
    # angle of every cell centre from each attitude's swept circle, degrees
    off = np.degrees(np.abs(np.arccos(np.clip(down @ centres.T, -1, 1)) - target))
    reach = off <= REACH_DEG
    sweep_cells = _inside_cells(_sweeps(dip).reshape(-1, 3) * flip).reshape(len(r), -1)
    tilt = np.degrees(np.arccos(np.clip(down[:, 2], -1, 1)))
    axis_up = np.array([up_exact(a, b) for a, b in zip(r, p)])
    turns = (r != 0).astype(int) + (p != 0)              # one-angle motions are easier to follow
    out = []
    for num, cells in enumerate(regions, start=1):
        entered = np.array([np.unique(row[np.isin(row, cells)]).size for row in sweep_cells])
        score = reach[:, cells].sum(axis=1)
        centre = centres[cells].mean(axis=0)
        centre = centre / np.linalg.norm(centre) if np.linalg.norm(centre) > 1e-9 else centres[cells[0]]
        # A sweep that enters the region first; then the most cells within reach, where near-ties are
        # common (every circle's band has the same area); among them, for a large region, the sweep
        # centred on it (gravity nearest the region's centre); then the simplest motion: one angle,
        # least tilt, a body axis straight up.
        good = score >= score.max() - score.max() // 4
        around = (np.round(np.degrees(np.arccos(np.clip(down @ centre, -1, 1))) / STEP_DEG)
                  if cells.size >= LARGE_REGION else np.zeros(len(r)))
        order = np.lexsort((~axis_up, np.round(tilt, 6), turns, -entered, around, ~good, entered == 0))
        a = int(order[0])
        up = axis_name(-down[a] * flip)
        hits = np.isin(sweep_cells[a], cells)
        if not hits.any():
            # the circle passes near the cells but the step misses them: the headings nearest them
            c = centres[cells].mean(axis=0)
            v = _sweeps(dip)[a]
            hits = (v @ c) >= np.max(v @ c) - 1e-9
        turn = _turn_words(hits)
        text = f"{_attitude_words(r[a], p[a], up)}, and {turn}"
        if cells.size >= LARGE_REGION and entered[a] < cells.size / 2:
            text += f"; one turn enters {entered[a]} of its {cells.size} cells: repeat at other tilts"
        out.append(MotionNeeded(num, cells, centre * flip, float(r[a]), float(p[a]), up, turn,
                                int(entered[a]), text))
    return out


def motions_for_field(mag_cal: np.ndarray, dip_deg: float = DEFAULT_DIP_DEG, frame: str = "z-down") -> list:
    """:func:`motions_needed` of the cells that the calibrated field ``mag_cal`` (N, 3; Gauss, body axes) visits."""
    idx = region_index(np.asarray(mag_cal, float))
    occ = np.bincount(idx[idx >= 0], minlength=N_REGIONS) > 0
    return motions_needed(occ, dip_deg, frame)


#: Regions listed one by one in the text report (the rest are counted).
LISTED = 6


def report_lines(motions: list, three_d: bool = True, listed: int | None = LISTED) -> list:
    """The text report's guidance lines from ``quality["motion_needed"]`` (dicts of :meth:`MotionNeeded.to_dict`).

    Parameters
    ----------
    motions : list of dict
    three_d : bool
        False for a 2-D calibration, which needs level turns only: the lines say the motions are
        for a 3-D one.
    listed : int or None
        Regions listed one by one (the rest are counted); None: all (the coverage figure's key).
    """
    listed = len(motions) if listed is None else listed
    head = "motion still needed" + ("" if three_d else " for a 3-D calibration") + ": "
    if not motions:
        return [head + "none (every region of the sphere has samples)"]
    out = [head + m["label"] for m in motions[:listed]]
    rest = motions[listed:]
    if rest:
        n = sum(len(m["cells"]) for m in rest)
        out.append(f"{head}{len(rest)} smaller region{'s' if len(rest) > 1 else ''} ({n} cell"
                   f"{'s' if n > 1 else ''}) more, numbered on the coverage figure")
    return out
