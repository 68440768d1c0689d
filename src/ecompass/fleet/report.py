"""The fleet report: one self-contained HTML page from a fleet output.

Built from the shared figure parts (:mod:`ecompass.figures.model`, rendered by
:func:`ecompass.html_report.render`): verdict counts, the field strength against
the World Magnetic Model by vehicle and over time, each vehicle's hard-iron
offsets over its life, the motor interference per vehicle, and a sortable table
of every row with a link to its file.
"""
from __future__ import annotations

import html
import os
from datetime import date

import numpy as np

from ..atomic import write_text
from ..figures.model import Figure, Panel, Trace
from .limits import LIMITS
from .store import read_fleet

VERDICT_COLOURS = {"ok": "#2ca02c", "warn": "#ff7f0e", "fail": "#d62728", "unreadable": "#7f7f7f"}
PALETTE = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf"]
TABLE_COLUMNS = [("file", "file"), ("instance", "mag"), ("vehicle", "vehicle"), ("date", "date"),
                 ("verdict", "verdict"), ("field_ratio", "field / WMM"), ("inclination_diff_deg", "incl. - WMM (deg)"),
                 ("onboard_offset_mg", "onboard |b| (mG)"), ("offset_change_mg", "fresh - onboard b (mG)"),
                 ("onboard_heading_deg", "onboard vs fresh (deg)"), ("motor_interference_pct", "interference (%)"),
                 ("motor_heading_error_deg", "hover heading err (deg)"), ("gyro_heading_deg", "vs gyro (deg)"),
                 ("reasons", "reasons")]

#: Sorts the table by a clicked header (numbers numerically, empty cells last).
SORT_SCRIPT = """
<script>
(function(){
  var t = document.getElementById('fleet-table'); if (!t) return;
  var heads = t.tHead.rows[0].cells;
  Array.prototype.forEach.call(heads, function(th, col){
    th.style.cursor = 'pointer';
    th.addEventListener('click', function(){
      var asc = th.dataset.sort !== 'asc';
      Array.prototype.forEach.call(heads, function(h){ delete h.dataset.sort; });
      th.dataset.sort = asc ? 'asc' : 'desc';
      var rows = Array.prototype.slice.call(t.tBodies[0].rows);
      rows.sort(function(a, b){
        var x = a.cells[col].dataset.v, y = b.cells[col].dataset.v;
        if (x === '' && y === '') return 0; if (x === '') return 1; if (y === '') return -1;
        var nx = parseFloat(x), ny = parseFloat(y);
        var c = (!isNaN(nx) && !isNaN(ny)) ? nx - ny : (x < y ? -1 : x > y ? 1 : 0);
        return asc ? c : -c;
      });
      rows.forEach(function(r){ t.tBodies[0].appendChild(r); });
      document.body.dataset.sorted = String(col) + (asc ? 'a' : 'd');
    });
  });
})();
</script>
"""


def _vehicle(r: dict) -> str:
    return r.get("vehicle_id") or (f"sysid {r['system_id']}" if r.get("system_id") is not None else "unknown")


def _year(d: str | None) -> float:
    if not d:
        return float("nan")
    y = date.fromisoformat(d)
    start = date(y.year, 1, 1)
    return y.year + (y - start).days / ((date(y.year + 1, 1, 1) - start).days)


def _f(v):
    return float("nan") if v is None else float(v)


def figures(rows: list) -> list:
    """The report's figures from fleet rows."""
    vehicles = sorted({_vehicle(r) for r in rows})
    vid = {v: i for i, v in enumerate(vehicles)}
    legend = "vehicles by number: " + ", ".join(f"{i}: {v}" for i, v in enumerate(vehicles))
    counts = {k: sum(1 for r in rows if r["verdict"] == k) for k in VERDICT_COLOURS}
    bars = Figure("verdicts", "Verdicts", f"{len(rows)} rows (one per log and magnetometer): "
                  + ", ".join(f"{k} {v}" for k, v in counts.items()),
                  [Panel("2d", "rows per verdict", "verdict (0 ok, 1 warn, 2 fail, 3 unreadable)", "rows",
                         traces=[Trace("bars", k, c, x=[i], y=[counts[k]])
                                 for i, (k, c) in enumerate(VERDICT_COLOURS.items())])])
    w, f, _, _ = LIMITS["field_ratio"]
    lim = [(1 + s * x, "#999999", f"{'+' if s > 0 else '-'}{x:.0%}") for x in (w, f) for s in (1, -1)]
    by_vehicle, over_time, drift, motor = [], [], [], []
    for v in vehicles:
        rs = sorted((r for r in rows if _vehicle(r) == v and r["verdict"] != "unreadable"),
                    key=lambda r: r.get("date") or "")
        c = PALETTE[vid[v] % len(PALETTE)]
        ratio = np.array([_f(r.get("field_ratio")) for r in rs])
        yr = np.array([_year(r.get("date")) for r in rs])
        by_vehicle.append(Trace("points", v, c, x=np.full(len(rs), vid[v]), y=ratio, size=6))
        over_time.append(Trace("points", v, c, x=yr, y=ratio, size=6))
        b = np.array([[_f(r.get("cal_offset_x_mg")), _f(r.get("cal_offset_y_mg")), _f(r.get("cal_offset_z_mg"))]
                      for r in rs]).reshape(-1, 3)
        good = np.all(np.isfinite(b), axis=1) & np.isfinite(yr)
        if good.sum() >= 1:
            first = b[good][0]
            drift.append(Trace("line", v, c, x=yr[good], y=np.linalg.norm(b[good] - first, axis=1)))
        mp = np.array([_f(r.get("motor_interference_pct")) for r in rs])
        motor.append(Trace("points", v, c, x=np.full(len(rs), vid[v]), y=mp, size=6))
    wm, fm, _, _ = LIMITS["interference_pct"]
    return [bars,
            Figure("field-ratio", "Field strength against the World Magnetic Model",
                   "Median onboard-corrected |m| over the WMM intensity at the log's GPS position and date; lines at "
                   f"the warn and fail limits ({w:.0%}, {f:.0%}: ArduPilot LogAnalyzer's field-change limits)",
                   [Panel("2d", "by vehicle", "vehicle (number)", "|m| / WMM", traces=by_vehicle, hlines=lim),
                    Panel("2d", "over time", "date (decimal year)", "|m| / WMM", traces=over_time, hlines=lim)],
                   notes=[legend]),
            Figure("offset-drift", "Hard-iron offsets over each vehicle's life",
                   "Distance of each fresh ecompass offset from the vehicle's first one, mG (a drifting vehicle "
                   "needs a new calibration)",
                   [Panel("2d", "", "date (decimal year)", "|b - b(first log)| (mG)", traces=drift)], notes=[legend]),
            Figure("interference", "Motor interference per vehicle",
                   "|M k u_max| as a % of the field (ArduPilot compassmot: below 30 % acceptable, above 60 % not)",
                   [Panel("2d", "", "vehicle (number)", "interference (%)", traces=motor,
                          hlines=[(wm, "#ff7f0e", f"{wm:g} %"), (fm, "#d62728", f"{fm:g} %")])], notes=[legend])]


def _cell(r: dict, key: str, href_base: str) -> str:
    v = r.get(key)
    if key == "vehicle":
        v = _vehicle(r)
    if key == "file":
        rel = os.path.relpath(r["file"], href_base) if href_base else r["file"]
        name = html.escape(os.path.basename(r["file"]))
        return (f'<td data-v="{html.escape(r["file"])}"><a href="{html.escape(rel.replace(os.sep, "/"))}">'
                f"{name}</a></td>")
    if key == "reasons":
        text = "; ".join(v or [])
        return f'<td data-v="{html.escape(text)}">{html.escape(text)}</td>'
    if key == "verdict":
        return (f'<td data-v="{html.escape(str(v))}" style="color:{VERDICT_COLOURS.get(v, "#000")}">'
                f"{html.escape(str(v))}</td>")
    if v is None:
        return '<td data-v=""></td>'
    if isinstance(v, float):
        return f'<td data-v="{v!r}">{v:.3g}</td>'
    return f'<td data-v="{html.escape(str(v))}">{html.escape(str(v))}</td>'


def table_html(rows: list, href_base: str = "") -> str:
    """The sortable table (click a header), each row linking to its file (relative to ``href_base``)."""
    head = "".join(f"<th>{html.escape(t)}</th>" for _, t in TABLE_COLUMNS)
    body = "\n".join("<tr>" + "".join(_cell(r, k, href_base) for k, _ in TABLE_COLUMNS) + "</tr>" for r in rows)
    return (f'<table class="tbl" id="fleet-table"><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>'
            + SORT_SCRIPT)


def render(rows: list, title: str, href_base: str = "") -> str:
    """The page as text."""
    from ..html_report import Section, render as render_page

    counts = {k: sum(1 for r in rows if r["verdict"] == k) for k in VERDICT_COLOURS}
    lines = [f"{k}: {v} rows" for k, v in counts.items()]
    limits = [f"{name}: warn above {w}, fail above {f} ({unit}); {src}" for name, (w, f, unit, src) in LIMITS.items()]
    sections = [Section("Verdicts", lines=lines, figures=figures(rows)),
                Section("Logs", html=table_html(rows, href_base)),
                Section("Limits", lines=limits)]
    return render_page(title, sections, subtitle=f"{len(rows)} rows from {len({r['hash'] for r in rows})} logs")


def write_report(out: str, path: str) -> None:
    """Write the report of fleet output ``out`` to ``path`` (atomically)."""
    rows = read_fleet(out).to_pylist()
    base = os.path.dirname(os.path.abspath(path))
    write_text(path, render(rows, "ecompass fleet report", base))
