"""The figure description shared by every renderer.

A :class:`Figure` is a titled, captioned list of :class:`Panel` (side by side);
a panel is 2-D, 3-D, a coverage map or a table, and holds :class:`Trace`
objects plus vertical spans and lines (for time series). Everything is plain
numpy arrays, strings and colours (``#rrggbb``), so a figure can be drawn by
plotly.js (:mod:`ecompass.figures.plotly_json`), by matplotlib
(:mod:`ecompass.figures.png`), or sent as JSON to a browser.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Trace kinds and what they draw.
TRACE_KINDS = {
    "points": "markers at (x, y[, z])",
    "line": "a polyline through (x, y[, z]); NaN breaks it",
    "bars": "bars at centres x with heights y and width `width`",
    "surface": "a wireframe/surface from 2-D grids x, y, z",
    "mesh": "triangles: vertices x, y, z and faces i, j, k (0-based)",
    "cells": "rectangles [x0, x1] x [y0, y1] filled by `values`; `empty` ones are marked",
    "labels": "short texts `text` centred at (x, y), with `hover` texts (the numbered coverage regions)",
}
PANEL_KINDS = ("2d", "3d", "map", "table")


@dataclass
class Trace:
    """One drawn element.

    Attributes
    ----------
    kind : str
        One of :data:`TRACE_KINDS`.
    name : str
        Legend label ("" for none).
    colour : str
        ``#rrggbb``.
    x, y, z : numpy.ndarray or None
        Coordinates, in the units of the panel's axis labels.
    size : float
        Marker size (points) or line width (points).
    opacity : float
        0..1.
    extra : dict
        Kind-specific arrays: ``width`` (bars); ``i, j, k`` (mesh);
        ``x0, x1, y0, y1, values, empty, text`` (cells); ``text, hover`` (labels).
    """

    kind: str
    name: str = ""
    colour: str = "#1f77b4"
    x: np.ndarray | None = None
    y: np.ndarray | None = None
    z: np.ndarray | None = None
    size: float = 2.0
    opacity: float = 1.0
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.kind not in TRACE_KINDS:
            raise ValueError(f"unknown trace kind {self.kind!r}")
        for a in ("x", "y", "z"):
            v = getattr(self, a)
            if v is not None:
                setattr(self, a, np.asarray(v, float))

    def count(self) -> int:
        """Number of points (markers) drawn, 0 for non-point kinds."""
        return 0 if self.x is None or self.kind != "points" else int(np.size(self.x))


@dataclass
class Panel:
    """One set of axes.

    Attributes
    ----------
    kind : {"2d", "3d", "map", "table"}
        ``map`` is a 2-D panel drawn with a fixed equal-area aspect.
    title : str
    xlabel, ylabel, zlabel : str
        Axis labels with units, e.g. ``"t (s)"``, ``"|m| (G)"``.
    traces : list of Trace
    spans : list of (float, float, str, str)
        Vertical bands ``(x0, x1, colour, label)`` behind the traces.
    vlines : list of (float, str, str)
        Vertical lines ``(x, colour, label)``.
    hlines : list of (float, str, str)
        Horizontal lines ``(y, colour, label)``.
    equal : bool
        Equal axis scales (spheres, ellipses).
    columns, rows : list
        Table header and rows (``kind == "table"``).
    yrange : (float, float) or None
        Fixed y range (default: fitted to the data).
    """

    kind: str = "2d"
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    zlabel: str = ""
    traces: list = field(default_factory=list)
    spans: list = field(default_factory=list)
    vlines: list = field(default_factory=list)
    hlines: list = field(default_factory=list)
    equal: bool = False
    columns: list = field(default_factory=list)
    rows: list = field(default_factory=list)
    yrange: tuple | None = None

    def __post_init__(self):
        if self.kind not in PANEL_KINDS:
            raise ValueError(f"unknown panel kind {self.kind!r}")


@dataclass
class Figure:
    """A titled figure of one or more panels side by side.

    Attributes
    ----------
    name : str
        File-name stem and HTML id (``[a-z0-9-]``), e.g. ``"sphere"``.
    title : str
    caption : str
        One line saying what to look for.
    panels : list of Panel
    notes : list of str
        Lines shown under the figure in the HTML report.
    key : list of str
        Lines that explain marks drawn in the figure (the motion for each numbered empty region):
        under the caption in the PNG file too.
    """

    name: str
    title: str
    caption: str
    panels: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    key: list = field(default_factory=list)

    def point_count(self) -> int:
        """Markers drawn over all panels."""
        return sum(t.count() for p in self.panels for t in p.traces)
