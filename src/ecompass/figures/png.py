"""A :class:`~ecompass.figures.model.Figure` as a PNG file (matplotlib, Agg; no display needed).

The same figures as the HTML report, for papers and scripts
(``calibrate --plot DIR``, ``heading --plot DIR``). matplotlib is imported
only here (extra ``report``).
"""
from __future__ import annotations

import os
import textwrap

import numpy as np

from ..errors import UserError
from .model import Figure, Panel

#: Inches per panel, and resolution.
PANEL_SIZE = (5.2, 4.2)
DPI = 110


def _figure_class():
    try:
        from matplotlib.figure import Figure as MplFigure
    except ImportError:
        raise UserError("PNG figures need matplotlib; install it with pip install 'ecompass[report]'") from None
    return MplFigure


def _draw_2d(ax, p: Panel) -> None:
    from matplotlib.patches import Rectangle

    for x0, x1, colour, label in p.spans:
        ax.axvspan(x0, x1, color=colour, alpha=0.25, lw=0)
    for tr in p.traces:
        if tr.kind == "points":
            ax.plot(tr.x, tr.y, ".", ms=max(tr.size, 1.5), color=tr.colour, alpha=tr.opacity, label=tr.name or None)
        elif tr.kind == "line":
            ax.plot(tr.x, tr.y, "-", lw=max(tr.size * 0.6, 0.6), color=tr.colour, alpha=tr.opacity,
                    label=tr.name or None)
        elif tr.kind == "bars":
            ax.bar(tr.x, tr.y, width=tr.extra.get("width", 1.0), color=tr.colour, alpha=min(tr.opacity, 0.8),
                   label=tr.name or None)
        elif tr.kind == "cells":
            e = tr.extra
            vals = np.asarray(e["values"], float)
            top = max(float(vals.max()) if vals.size else 1.0, 1.0)
            for x0, x1, y0, y1, v, emp in zip(e["x0"], e["x1"], e["y0"], e["y1"], vals, e["empty"]):
                if emp:
                    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="#f4a6a6", edgecolor="white",
                                           hatch="xx", lw=0.5))
                else:
                    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, facecolor="#1f77b4", edgecolor="white",
                                           alpha=0.25 + 0.75 * np.sqrt(v / top), lw=0.5))
            ax.set_xlim(0, 360)
            ax.set_ylim(-1, 1)
            ax.set_xticks(range(0, 361, 45))
        elif tr.kind == "labels":
            for x, y, s in zip(tr.x, tr.y, tr.extra["text"]):
                ax.text(x, y, s, ha="center", va="center", fontsize=9, fontweight="bold", color=tr.colour,
                        bbox={"boxstyle": "round,pad=0.15", "facecolor": "white", "alpha": 0.8, "lw": 0})
    for x, colour, label in p.vlines:
        ax.axvline(x, color=colour, ls="--", lw=0.9, label=label)
    for y, colour, label in p.hlines:
        ax.axhline(y, color=colour, ls=":", lw=0.9, label=label)
    if p.equal:
        ax.set_aspect("equal", adjustable="datalim")
    if p.yrange is not None:
        ax.set_ylim(*p.yrange)
    ax.grid(True, alpha=0.3)


def _draw_3d(ax, p: Panel) -> None:
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for tr in p.traces:
        if tr.kind == "points":
            ax.scatter(tr.x, tr.y, tr.z, s=max(tr.size, 1.0), color=tr.colour, alpha=tr.opacity,
                       label=tr.name or None, depthshade=False)
        elif tr.kind == "line":
            ax.plot(tr.x, tr.y, tr.z, color=tr.colour, lw=tr.size)
        elif tr.kind == "surface":
            ax.plot_wireframe(tr.x, tr.y, tr.z, color=tr.colour, lw=0.3, alpha=0.5)
        elif tr.kind == "mesh":
            e = tr.extra
            ax.plot_trisurf(tr.x, tr.y, tr.z, triangles=np.column_stack([e["i"], e["j"], e["k"]]),
                            color=tr.colour, alpha=tr.opacity, lw=0)
        if tr.x is not None and tr.x.size:
            pts = np.column_stack([np.ravel(tr.x), np.ravel(tr.y), np.ravel(tr.z)])
            pts = pts[np.all(np.isfinite(pts), axis=1)]
            if len(pts):
                lo, hi = np.minimum(lo, pts.min(0)), np.maximum(hi, pts.max(0))
    if p.equal and np.all(np.isfinite(lo)):
        c, r = (lo + hi) / 2, float(np.max(hi - lo)) / 2
        ax.set_xlim(c[0] - r, c[0] + r)
        ax.set_ylim(c[1] - r, c[1] + r)
        ax.set_zlim(c[2] - r, c[2] + r)
        ax.set_box_aspect((1, 1, 1))
    ax.set_zlabel(p.zlabel)


def _draw_table(ax, p: Panel) -> None:
    ax.axis("off")
    if p.rows:
        t = ax.table(cellText=[[str(c) for c in r] for r in p.rows], colLabels=list(p.columns), loc="center",
                     cellLoc="left")
        t.auto_set_font_size(False)
        t.set_fontsize(8)
        t.scale(1.0, 1.4)


def render(fig: Figure):
    """The figure as a matplotlib Figure (not shown, not saved)."""
    MplFigure = _figure_class()
    n = max(len(fig.panels), 1)
    size = (PANEL_SIZE[0] * n + 0.6, PANEL_SIZE[1] + 1.2)
    mf = MplFigure(figsize=size, layout="constrained")
    mf.suptitle(fig.title, fontsize=12)
    for k, p in enumerate(fig.panels):
        ax = mf.add_subplot(1, n, k + 1, projection="3d" if p.kind == "3d" else None)
        if p.kind == "3d":
            _draw_3d(ax, p)
        elif p.kind == "table":
            _draw_table(ax, p)
        else:
            _draw_2d(ax, p)
        if p.kind != "table":
            ax.set_xlabel(p.xlabel)
            ax.set_ylabel(p.ylabel)
        if p.title:
            ax.set_title(p.title, fontsize=10)
        handles, labels = ax.get_legend_handles_labels()
        if labels:
            uniq = dict(zip(labels, handles))
            ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc="best", markerscale=3)
    _caption(mf, fig.caption, fig.key)
    return mf


#: Fraction of the figure's width the caption may fill, and its font size (points).
CAPTION_WIDTH = 0.96
CAPTION_FONT = 8


def _caption(mf, text: str, key=()) -> None:
    """Put ``text`` (and the ``key`` lines) under the panels, wrapped so that the drawn extent fits the width.

    Characters per line are only a guess at the width (letters differ), so
    the caption is measured with the renderer and wrapped narrower until it
    fits; the panels are then laid out above the height it takes.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    if mf.canvas is None or not hasattr(mf.canvas, "get_renderer"):
        FigureCanvasAgg(mf)
    renderer = mf.canvas.get_renderer()
    fig_w, fig_h = mf.bbox.width, mf.bbox.height
    t = mf.text(0.5, 0.01, "", ha="center", va="bottom", fontsize=CAPTION_FONT, color="#333333")
    paragraphs = [p for p in [text, *key] if p]
    width = max(20, max((len(p) for p in paragraphs), default=0) + 1)
    while True:
        t.set_text("\n".join(line for p in paragraphs for line in textwrap.wrap(p, width=width)))
        box = t.get_window_extent(renderer)
        if box.width <= CAPTION_WIDTH * fig_w or width <= 20:
            break
        width = max(20, int(width * CAPTION_WIDTH * fig_w / box.width) - 1)
    bottom = min(0.4, (box.height + 0.02 * fig_h) / fig_h + 0.02)
    mf.get_layout_engine().set(rect=(0, bottom, 1, 1 - bottom))


def save(fig: Figure, path: str, dpi: int = DPI) -> str:
    """Write the figure as a PNG file; returns ``path``."""
    mf = render(fig)
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        mf.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    except OSError as exc:
        raise UserError(f"cannot write {path}: {exc.strerror}") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def save_all(figures, out_dir: str, dpi: int = DPI) -> list:
    """Each figure as ``out_dir/NN-name.png`` (directory created if needed); returns the paths."""
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--plot {out_dir}: cannot create the directory: {exc.strerror}") from None
    return [save(f, os.path.join(out_dir, f"{k:02d}-{f.name}.png"), dpi) for k, f in enumerate(figures, start=1)]
