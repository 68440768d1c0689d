"""A :class:`~ecompass.figures.model.Figure` as a Plotly figure dict (``{"data": [...], "layout": {...}}``).

Only plain dicts and lists come out (JSON-ready, numbers rounded to what the
eye can tell), so no Python plotly is needed: the page draws them with
``Plotly.newPlot(div, fig.data, fig.layout)`` (the report inlines plotly.js
once; the live view serves the same file and sends these dicts as updates).
"""
from __future__ import annotations

import json

import numpy as np

from .model import Figure, Panel, Trace

#: Significant digits kept for coordinates.
DIGITS = 5
#: Gap between side-by-side panels, fraction of the width.
GAP = 0.06


def _list(a) -> list:
    """Array as a list, rounded, with NaN/inf as None (plotly's gap)."""
    a = np.asarray(a, float)
    if a.size == 0:
        return []
    scale = np.nanmax(np.abs(a[np.isfinite(a)])) if np.isfinite(a).any() else 1.0
    dec = int(max(0, DIGITS - 1 - np.floor(np.log10(scale)))) if scale > 0 else DIGITS
    r = np.round(a, dec)
    out = r.astype(object)
    out[~np.isfinite(a)] = None
    return out.tolist()


def _axis_ref(k: int) -> tuple:
    return ("x", "y") if k == 0 else (f"x{k + 1}", f"y{k + 1}")


def _trace(tr: Trace, kind: str, axes: dict, show_legend: bool) -> list:
    common = dict(name=tr.name, legendgroup=tr.name or None, showlegend=bool(tr.name) and show_legend,
                  opacity=tr.opacity)
    if tr.kind in ("points", "line"):
        mode = "markers" if tr.kind == "points" else "lines"
        style = {"marker": {"size": tr.size, "color": tr.colour}} if mode == "markers" else \
            {"line": {"width": tr.size, "color": tr.colour}}
        if kind == "3d":
            return [dict(type="scatter3d", mode=mode, x=_list(tr.x), y=_list(tr.y), z=_list(tr.z),
                         **style, **common, **axes)]
        return [dict(type="scattergl" if tr.x.size > 5000 else "scatter", mode=mode, x=_list(tr.x),
                     y=_list(tr.y), **style, **common, **axes)]
    if tr.kind == "bars":
        return [dict(type="bar", x=_list(tr.x), y=_list(tr.y), width=float(tr.extra.get("width", 1.0)),
                     marker={"color": tr.colour}, **common, **axes)]
    if tr.kind == "surface":
        return [dict(type="surface", x=_list(tr.x), y=_list(tr.y), z=_list(tr.z), opacity=tr.opacity,
                     colorscale=[[0, tr.colour], [1, tr.colour]], showscale=False, name=tr.name,
                     hoverinfo="skip", **axes)]
    if tr.kind == "mesh":
        e = tr.extra
        return [dict(type="mesh3d", x=_list(tr.x), y=_list(tr.y), z=_list(tr.z), i=np.asarray(e["i"]).tolist(),
                     j=np.asarray(e["j"]).tolist(), k=np.asarray(e["k"]).tolist(), color=tr.colour,
                     opacity=tr.opacity, name=tr.name, hoverinfo="skip", **axes)]
    if tr.kind == "cells":
        # Hover text at the cell centres; the cells themselves are layout shapes.
        e = tr.extra
        cx = 0.5 * (np.asarray(e["x0"]) + np.asarray(e["x1"]))
        cy = 0.5 * (np.asarray(e["y0"]) + np.asarray(e["y1"]))
        empty = np.asarray(e["empty"], bool)
        out = [dict(type="scatter", mode="markers", x=_list(cx), y=_list(cy), text=list(e["text"]),
                    hoverinfo="text", marker={"size": 6, "color": "rgba(0,0,0,0)"}, showlegend=False, **axes)]
        if empty.any():
            out.append(dict(type="scatter", mode="markers", x=_list(cx[empty]), y=_list(cy[empty]),
                            marker={"symbol": "x", "size": 7, "color": "#d62728"}, name="empty region",
                            hoverinfo="skip", showlegend=show_legend, **axes))
        return out
    if tr.kind == "labels":
        return []                   # layout annotations (a white box over the cell's marker): _labels
    raise ValueError(tr.kind)


def _labels(tr: Trace, xref: str, yref: str) -> list:
    e = tr.extra
    return [dict(x=float(x), y=float(y), xref=xref, yref=yref, text=f"<b>{t}</b>", hovertext=h, showarrow=False,
                 bgcolor="#ffffff", opacity=0.9, borderpad=1, font={"size": 13, "color": tr.colour})
            for x, y, t, h in zip(tr.x, tr.y, e["text"], e.get("hover", e["text"]))]


def _cell_shapes(tr: Trace, xref: str, yref: str) -> list:
    e = tr.extra
    vals = np.asarray(e["values"], float)
    top = max(float(np.max(vals)) if vals.size else 1.0, 1.0)
    out = []
    for x0, x1, y0, y1, v, emp in zip(e["x0"], e["x1"], e["y0"], e["y1"], vals, e["empty"]):
        if emp:
            fill = "#f4a6a6"
        else:
            s = 0.25 + 0.75 * np.sqrt(v / top)       # darker blue for more samples
            fill = f"rgba(31,119,180,{s:.2f})"
        out.append(dict(type="rect", xref=xref, yref=yref, x0=float(x0), x1=float(x1), y0=float(y0),
                        y1=float(y1), fillcolor=fill, line={"width": 0.5, "color": "#ffffff"}, layer="below"))
    return out


def to_plotly(fig: Figure, height: int | None = None) -> dict:
    """The figure as a Plotly figure dict.

    Parameters
    ----------
    fig : Figure
    height : int, optional
        Pixels (default 420, 560 for a figure with a 3-D panel).

    Returns
    -------
    dict
        ``{"data": [...], "layout": {...}}``, JSON-serialisable.
    """
    n = len(fig.panels)
    if height is None:
        height = 560 if any(p.kind == "3d" for p in fig.panels) else 420
    width = (1.0 - GAP * (n - 1)) / max(n, 1)
    data, shapes, annotations = [], [], []
    layout = {"height": height, "margin": {"l": 60, "r": 20, "t": 40, "b": 50},
              "legend": {"orientation": "h", "y": -0.18}, "hovermode": "closest",
              "template": None, "plot_bgcolor": "#ffffff", "paper_bgcolor": "#ffffff"}
    n2d = n3d = 0
    for k, p in enumerate(fig.panels):
        dom = [round(k * (width + GAP), 4), round(k * (width + GAP) + width, 4)]
        if p.title:
            annotations.append(dict(text=p.title, x=(dom[0] + dom[1]) / 2, y=1.0, xref="paper", yref="paper",
                                    xanchor="center", yanchor="bottom", showarrow=False, font={"size": 13}))
        if p.kind == "table":
            cols = list(zip(*p.rows)) if p.rows else [[] for _ in p.columns]
            data.append(dict(type="table", domain={"x": dom, "y": [0, 1]},
                             header={"values": list(p.columns), "align": "left", "fill": {"color": "#e8e8e8"}},
                             cells={"values": [list(c) for c in cols], "align": "left"}))
            continue
        if p.kind == "3d":
            name = "scene" if n3d == 0 else f"scene{n3d + 1}"
            n3d += 1
            axes = {"scene": name}
            layout[name] = {"domain": {"x": dom, "y": [0, 1]}, "aspectmode": "data" if p.equal else "auto",
                            "camera": {"eye": {"x": 1.3, "y": 1.3, "z": 0.9}},
                            "xaxis": {"title": {"text": p.xlabel}}, "yaxis": {"title": {"text": p.ylabel}},
                            "zaxis": {"title": {"text": p.zlabel}}}
            for tr in p.traces:
                data += _trace(tr, "3d", axes, show_legend=(k == 0))
            continue
        xa, ya = _axis_ref(n2d)
        n2d += 1
        xkey, ykey = "xaxis" + xa[1:], "yaxis" + ya[1:]
        layout[xkey] = {"domain": dom, "anchor": ya, "title": {"text": p.xlabel}, "showgrid": True,
                        "gridcolor": "#e5e5e5", "zeroline": False}
        layout[ykey] = {"anchor": xa, "title": {"text": p.ylabel}, "showgrid": True, "gridcolor": "#e5e5e5",
                        "zeroline": False}
        if p.equal:
            layout[ykey]["scaleanchor"] = xa
        if p.yrange is not None:
            layout[ykey]["range"] = [float(p.yrange[0]), float(p.yrange[1])]
        if p.kind == "map":
            layout[xkey].update(range=[0, 360], dtick=45)
            layout[ykey].update(range=[-1, 1])
        axes = {"xaxis": xa, "yaxis": ya}
        for tr in p.traces:
            data += _trace(tr, "2d", axes, show_legend=True)
            if tr.kind == "cells":
                shapes += _cell_shapes(tr, xa, ya)
            if tr.kind == "labels":
                annotations += _labels(tr, xa, ya)
        seen = set()
        for x0, x1, colour, label in p.spans:
            shapes.append(dict(type="rect", xref=xa, yref=f"{ya} domain", x0=x0, x1=x1, y0=0, y1=1,
                               fillcolor=colour, opacity=0.25, line={"width": 0}, layer="below"))
            seen.add((label, colour))
        for x, colour, label in p.vlines:
            shapes.append(dict(type="line", xref=xa, yref=f"{ya} domain", x0=x, x1=x, y0=0, y1=1,
                               line={"color": colour, "width": 1, "dash": "dash"}))
            seen.add((label, colour))
        for y, colour, label in p.hlines:
            shapes.append(dict(type="line", xref=f"{xa} domain", yref=ya, x0=0, x1=1, y0=y, y1=y,
                               line={"color": colour, "width": 1, "dash": "dot"}))
            seen.add((label, colour))
        # Shapes have no legend: a dummy trace per kind of span/line names it.
        for label, colour in sorted(seen):
            data.append(dict(type="scatter", mode="lines", x=[None], y=[None], name=label,
                             line={"color": colour, "width": 6 if label == "rejected" else 1.5},
                             showlegend=True, **axes))
    layout["shapes"] = shapes
    layout["annotations"] = annotations
    if any(d.get("type") == "bar" for d in data):
        layout["barmode"] = "overlay"
    return {"data": data, "layout": layout}


def to_json(fig: Figure, **kw) -> str:
    """:func:`to_plotly` as compact JSON text (safe to embed in a ``<script>`` element)."""
    return json.dumps(to_plotly(fig, **kw), separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
