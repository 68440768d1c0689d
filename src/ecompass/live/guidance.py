"""The live view's guidance: the motion still needed, from :mod:`ecompass.motion_needed`.

The same words as the report's coverage figure and the text report (one
function, :func:`ecompass.motion_needed.motions_needed`), on the kept
samples' calibrated field.
"""
from __future__ import annotations

import numpy as np

from ..coverage import N_REGIONS, region_index
from ..motion_needed import cell_centres, motions_needed


def region_centres() -> np.ndarray:
    """Unit centre direction of each of the 100 equal-area regions, shape (100, 3)."""
    return cell_centres().copy()


def occupied(mag_cal: np.ndarray) -> np.ndarray:
    """Boolean (100,) of regions holding at least one sample."""
    idx = region_index(mag_cal)
    return np.bincount(idx[idx >= 0], minlength=N_REGIONS) > 0


def motions(mag_cal: np.ndarray, dip_deg: float, frame: str = "z-down", limit: int = 3) -> list[dict]:
    """Motions that would fill the empty regions, largest region first.

    Parameters
    ----------
    mag_cal : numpy.ndarray, shape (N, 3)
        Calibrated field of the kept samples, Gauss, body axes.
    dip_deg : float
        Inclination of the field, degrees (the fitted dip; NaN before a fit).
    frame : {"z-down", "z-up"}
        Body frame, to name roll and pitch the right way round.
    limit : int
        Regions returned at most.

    Returns
    -------
    list of dict
        ``text`` (the region and its motion, as the report prints it), ``regions`` (its empty cells).
    """
    out = motions_needed(occupied(mag_cal), dip_deg, frame)
    return [{"text": m.label(), "regions": int(m.cells.size)} for m in out[:limit]]
