"""The motion still needed, derived from the empty regions of the sphere of field directions.

For an empty region with centre direction ``u`` (calibrated field, body
axes) the body must be turned so that the field points along ``u``. Of all
such attitudes the one nearest to level is named: the gravity direction
``d`` lies on the cone ``d . u = sin(dip)`` around ``u``, and the point of
the cone closest to body "down" gives the least tilt. Its roll and pitch
name the motion ("roll left past 60 deg"), its heading the direction to face
(from magnetic north, which the user can find from the sensor itself).
Empty regions that need the same motion are grouped; the largest groups
come first.
"""
from __future__ import annotations

import numpy as np

from ..coverage import BANDS, N_REGIONS, _CUM, _Z_EDGES, region_index
from ..heading import heading_deg

COMPASS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
#: Motions are named in steps of this many degrees of tilt.
STEP_DEG = 15


def region_centres() -> np.ndarray:
    """Unit centre direction of each of the 100 equal-area regions, shape (100, 3)."""
    out = np.empty((N_REGIONS, 3))
    for b, count in enumerate(BANDS):
        z = 0.5 * (_Z_EDGES[b] + _Z_EDGES[b + 1])
        lon = (np.arange(count) + 0.5) / count * 2 * np.pi
        s = np.sqrt(max(0.0, 1 - z * z))
        out[_CUM[b]:_CUM[b + 1]] = np.column_stack([s * np.cos(lon), s * np.sin(lon), np.full(count, z)])
    return out


def nearest_level_down(u: np.ndarray, dip_deg: float) -> np.ndarray:
    """Gravity directions (body FRD) nearest level for which the field points along ``u``.

    Parameters
    ----------
    u : numpy.ndarray, shape (N, 3)
        Unit field directions, body axes.
    dip_deg : float
        Field inclination below the horizontal, degrees.
    """
    c, s = np.sin(np.radians(dip_deg)), np.cos(np.radians(dip_deg))
    z = np.array([0.0, 0.0, 1.0])
    w = z - u[:, 2:3] * u
    n = np.linalg.norm(w, axis=1, keepdims=True)
    # Field along body z: any direction on the cone is as level as any other.
    w = np.where(n > 1e-9, w / np.where(n > 1e-9, n, 1), np.array([1.0, 0.0, 0.0]))
    return c * u + s * w


def occupied(mag_cal: np.ndarray) -> np.ndarray:
    """Boolean (100,) of regions holding at least one sample."""
    idx = region_index(mag_cal)
    return np.bincount(idx[idx >= 0], minlength=N_REGIONS) > 0


def motions(mag_cal: np.ndarray, dip_deg: float, frame: str = "z-down", limit: int = 3) -> list[dict]:
    """Motions that would fill the empty regions, largest group first.

    Parameters
    ----------
    mag_cal : numpy.ndarray, shape (N, 3)
        Calibrated field of the kept samples, Gauss, body axes.
    dip_deg : float
        Inclination of the field, degrees (the fitted dip).
    frame : {"z-down", "z-up"}
        Body frame, to name roll and pitch the right way round.
    limit : int
        Groups returned at most.

    Returns
    -------
    list of dict
        ``text`` (the motion), ``regions`` (how many empty regions it fills).
    """
    empty = np.flatnonzero(~occupied(mag_cal))
    if empty.size == 0:
        return []
    u = region_centres()[empty]
    if frame == "z-up":
        u = u * np.array([1.0, -1.0, -1.0])     # FLU -> FRD, so "left" and "nose down" mean the same
    d = nearest_level_down(u, dip_deg if np.isfinite(dip_deg) else 60.0)
    pitch = np.degrees(np.arcsin(np.clip(d[:, 0], -1, 1)))      # + nose down
    roll = np.degrees(np.arctan2(d[:, 1], d[:, 2]))             # + right side down
    head = heading_deg(d, u)
    groups: dict = {}
    for r, p, h, dz in zip(roll, pitch, head, d[:, 2]):
        face = COMPASS[int(((h if np.isfinite(h) else 0.0) + 22.5) // 45) % 8]
        if dz < -0.5:
            key, ang = "upside down", 180 - abs(r)
        elif abs(p) >= abs(r):
            key, ang = ("nose down" if p > 0 else "nose up"), abs(p)
        else:
            key, ang = ("roll right" if r > 0 else "roll left"), abs(r)
        g = groups.setdefault((key, face, int(ang // (2 * STEP_DEG))), {"angles": [], "regions": 0})
        g["angles"].append(ang)
        g["regions"] += 1
    out = []
    for (key, face, _), g in sorted(groups.items(), key=lambda kv: -kv[1]["regions"]):
        past = int(min(g["angles"]) // STEP_DEG * STEP_DEG)
        if key == "upside down":
            what = "turn it upside down"
        elif past < STEP_DEG:
            what = "tilt it a little (under 15 deg) " + {"nose down": "nose down", "nose up": "nose up",
                                                         "roll right": "to the right",
                                                         "roll left": "to the left"}[key]
        else:
            what = {"nose down": "point the nose down", "nose up": "point the nose up",
                    "roll right": "roll right", "roll left": "roll left"}[key] + f" past {past} deg"
        out.append({"text": f"{what}, facing magnetic {face} ({g['regions']} empty region"
                            f"{'s' if g['regions'] > 1 else ''})", "regions": g["regions"]})
    return out[:limit]
