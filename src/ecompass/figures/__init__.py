"""Figures of a calibration or a heading run, as data, and two ways to draw them.

One description, two renderers, so the HTML report, the PNG files and the
live browser view show the same pictures:

- :mod:`ecompass.figures.model`: the figure description (:class:`Figure`,
  :class:`Panel`, :class:`Trace`): plain numpy arrays and labels, no plotting
  library.
- :mod:`ecompass.figures.data`: array functions behind the figures (points by
  class with their colours, ellipsoid mesh, equal-area coverage cells with the
  empty ones, rejected spans, segment boundaries, |m| and dip series,
  expected heading error against tilt).
- :mod:`ecompass.figures.calibration` and :mod:`ecompass.figures.heading`:
  the figures of a calibration and of a heading run, each with its caption.
- :mod:`ecompass.figures.plotly_json`: a figure as a Plotly figure dict
  (JSON-ready; drawn by plotly.js, no Python plotly needed).
- :mod:`ecompass.figures.png`: a figure as a PNG file (matplotlib).
"""
from .model import Figure, Panel, Trace

__all__ = ["Figure", "Panel", "Trace"]
