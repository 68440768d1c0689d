"""One self-contained HTML page: the text report, the warnings and the figures.

Everything is inlined (plotly.js once, from the installed plotly package; the
figure dicts as JSON), so the page needs no network and no server: it can be
mailed or attached to a ticket. Each figure is drawn by
``Plotly.newPlot``; tables are plain HTML. When every figure is drawn the
page sets ``document.body.dataset.rendered`` to the number drawn (the
browser test reads it).
"""
from __future__ import annotations

import html
import json
from dataclasses import dataclass, field

from . import __version__
from .figures.model import Figure

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0 auto;max-width:1200px;
padding:1em 2em;color:#222}
h1{font-size:1.5em;margin-bottom:.2em}h2{font-size:1.15em;margin:1.6em 0 .2em}
.meta{color:#666;font-size:.9em}.caption{margin:.2em 0 .4em;color:#333}
pre{background:#f6f6f6;padding:.8em;overflow-x:auto;font-size:.85em;line-height:1.35;white-space:pre-wrap}
.plot{width:100%;min-height:300px}ul.notes{font-size:.88em;color:#444;margin-top:.2em}
table.tbl{border-collapse:collapse;font-size:.9em}table.tbl td,table.tbl th{border:1px solid #ccc;
padding:.25em .6em;text-align:left}table.tbl th{background:#eee}
.warning{color:#a00000}.info{color:#555}nav a{margin-right:1em;font-size:.9em}
"""

#: Draws every figure; counts them into body[data-rendered]; errors go to the console (the test reads it).
SCRIPT = """
(function(){
  var figs = JSON.parse(document.getElementById('ecompass-figures').textContent);
  var names = Object.keys(figs), done = 0;
  var cfg = {responsive: true, displaylogo: false};
  names.forEach(function(name){
    var div = document.getElementById('plot-' + name);
    Plotly.newPlot(div, figs[name].data, figs[name].layout, cfg).then(function(){
      div.dataset.rendered = '1';
      done += 1;
      if (done === names.length) { document.body.dataset.rendered = String(done); }
    }, function(err){ console.error('figure ' + name + ': ' + err); });
  });
  if (names.length === 0) { document.body.dataset.rendered = '0'; }
})();
"""


@dataclass
class Section:
    """A part of the page: a heading, optional preformatted text, lines, figures, and ready HTML.

    ``html`` is inserted as it is (the caller escapes it), after the figures.
    """

    title: str
    text: str = ""
    lines: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    html: str = ""


def _lines_html(lines) -> str:
    out = []
    for ln in lines:
        cls = "warning" if ln.startswith("warning:") else "info" if ln.startswith("info:") else ""
        out.append(f'<li class="{cls}">{html.escape(ln)}</li>')
    return "<ul>" + "".join(out) + "</ul>" if out else ""


def _table_html(panel) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in panel.columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in panel.rows)
    return f'<table class="tbl"><tr>{head}</tr>{body}</table>'


def _figure_html(fig: Figure, plotted: dict) -> str:
    from .figures.plotly_json import to_plotly

    out = [f'<section class="figure" id="fig-{fig.name}"><h2>{html.escape(fig.title)}</h2>',
           f'<p class="caption">{html.escape(fig.caption)}</p>']
    if all(p.kind == "table" for p in fig.panels):
        out += [_table_html(p) for p in fig.panels]
    else:
        plotted[fig.name] = to_plotly(fig)
        h = plotted[fig.name]["layout"]["height"]
        out.append(f'<div class="plot" id="plot-{fig.name}" style="height:{h}px"></div>')
    if fig.key or fig.notes:
        out.append('<ul class="notes">' + "".join(f"<li>{html.escape(n)}</li>" for n in [*fig.key, *fig.notes])
                   + "</ul>")
    out.append("</section>")
    return "\n".join(out)


def render(title: str, sections: list, subtitle: str = "") -> str:
    """The whole page as text.

    Parameters
    ----------
    title : str
    sections : list of Section
    subtitle : str
        One line under the title (inputs, date).
    """
    from .figures.assets import plotly_js, plotly_version

    plotted: dict = {}
    body = []
    nav = []
    for s in sections:
        sid = "sec-" + "".join(ch if ch.isalnum() else "-" for ch in s.title.lower())
        nav.append(f'<a href="#{sid}">{html.escape(s.title)}</a>')
        body.append(f'<h2 id="{sid}">{html.escape(s.title)}</h2>')
        if s.text:
            body.append(f"<pre>{html.escape(s.text)}</pre>")
        body.append(_lines_html(s.lines))
        body += [_figure_html(f, plotted) for f in s.figures]
        if s.html:
            body.append(s.html)
    figs_json = json.dumps(plotted, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    js = plotly_js().replace("</script", "<\\/script")
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>", f"<style>{CSS}</style>",
        f"<script>{js}</script>", "</head><body>",
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="meta">{html.escape(subtitle)} &middot; ecompass {__version__}, figures by plotly.js '
        f"(plotly {html.escape(plotly_version())}), inlined: this page needs no network</p>",
        "<nav>" + "".join(nav) + "</nav>",
        *body,
        f'<script type="application/json" id="ecompass-figures">{figs_json}</script>',
        f"<script>{SCRIPT}</script>", "</body></html>", ""])
