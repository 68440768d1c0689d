"""The live view's 3-D figure: kept samples, the fitted ellipsoid, and the empty regions shaded."""
from __future__ import annotations

import numpy as np

from . import data as fd
from .model import Figure, Panel, Trace


def live_sphere_figure(raw_g: np.ndarray, offset, matrix, radius: float, fitted: bool) -> Figure:
    """Kept samples in raw space with the ellipsoid the calibration maps onto the sphere.

    Parameters
    ----------
    raw_g : numpy.ndarray, shape (N, 3)
        Kept raw field, Gauss, body axes.
    offset : array_like, shape (3,)
        Hard iron, Gauss (the samples' centre before a calibration).
    matrix : array_like, shape (3, 3)
        Soft iron ``M`` (identity before a calibration).
    radius : float
        Field strength, Gauss.
    fitted : bool
        Whether ``offset``/``matrix`` come from a calibration (the ellipsoid is drawn only then).
    """
    b, m = np.asarray(offset, float), np.asarray(matrix, float)
    cal = (raw_g - b) @ m.T
    cells = fd.coverage_cells(cal)
    empty = [c for c in cells if c.empty]
    traces = [Trace("points", f"kept samples ({len(raw_g)})", fd.FIT_COLOUR if not fitted else "#1f77b4",
                    raw_g[:, 0], raw_g[:, 1], raw_g[:, 2], size=3)]
    if fitted:
        x, y, z = fd.ellipsoid_mesh(b, m, radius, 16)
        traces.append(Trace("surface", "fitted ellipsoid", fd.FIT_COLOUR, x, y, z, opacity=0.12))
    if empty:
        v, f = fd.cells_mesh(empty, radius, steps=2)
        v = v @ np.linalg.inv(m).T + b          # the empty directions, where raw samples would land
        traces.append(Trace("mesh", f"empty regions ({len(empty)})", fd.EMPTY_COLOUR, v[:, 0], v[:, 1], v[:, 2],
                            opacity=0.35, extra=dict(i=f[:, 0], j=f[:, 1], k=f[:, 2])))
    return Figure("live-sphere", "Kept samples on the sphere",
                  "Raw field of the kept samples; shaded: the directions still empty.",
                  [Panel("3d", "kept samples", xlabel="x (G)", ylabel="y (G)", zlabel="z (G)", traces=traces,
                         equal=True)])
