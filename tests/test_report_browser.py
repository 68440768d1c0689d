"""The HTML reports in real headless Chromium with the network cut: every figure renders, no console
errors, no external requests; screenshots kept in build/test-artifacts/."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from browser import chromium_path, open_page
from conftest import shared
from ecompass.cli import main

pytest.importorskip("plotly")


def _check_page(path, screenshot: str, expect: list) -> dict:
    html = path.read_text(encoding="utf-8")
    # nothing on the page points outside it
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=[\"']?(https?:)?//", html, re.I)
    assert html.count("<script>") >= 2 and len(html) > 3e6          # plotly.js is inlined ...
    assert html.count("Plotly.newPlot") == 1                        # ... and our drawing script once
    with open_page(path) as b:
        b.page.wait_for_selector("body[data-rendered]")
        drawn = int(b.page.evaluate("document.body.dataset.rendered"))
        plots = b.page.eval_on_selector_all("div.plot", "els => els.map(e => [e.id, e.dataset.rendered || '', "
                                                        "e.querySelectorAll('svg.main-svg, canvas').length])")
        info = b.page.evaluate("""() => { const d = document.getElementById('plot-sphere');
            return d ? d.data.filter(t => t.type === 'scatter3d').reduce((s, t) => s + t.x.length, 0) : -1; }""")
        tables = b.page.eval_on_selector_all("table.tbl tr", "els => els.length")
        b.screenshot(screenshot)
        errors, external = list(b.console_errors), list(b.external_requests)
    ids = [p[0] for p in plots]
    assert ids == [f"plot-{n}" for n in expect]
    assert drawn == len(plots)
    assert all(p[1] == "1" and p[2] > 0 for p in plots), plots
    assert errors == [] and external == []
    return {"sphere_points": info, "table_rows": tables}


def test_demo_report_renders_offline(tmp_path, capsys):
    chromium_path()
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    path = tmp_path / "report.html"
    assert f"report: {path}" in out
    got = _check_page(path, "report-demo", ["sphere", "coverage", "magnitude", "dip", "residual", "tilt-error"])
    # the 3-D view holds every demo sample twice (before and after): 3559 each
    assert got["sphere_points"] == 2 * 3559
    cal = json.loads((tmp_path / "calibration.json").read_text())
    assert got["table_rows"] == 1 + len(cal["details"]["candidates"])    # model selection: header + candidates
    assert f"heading report: {tmp_path / 'heading.html'}" in out
    _check_page(tmp_path / "heading.html", "report-demo-heading", ["heading", "attitude", "error"])


def test_ros_bag_report_renders_offline(tmp_path):
    chromium_path()
    bag = shared("ros1/phidgets_imu_upside_down.bag")
    path = tmp_path / "ros.html"
    assert main(["calibrate", bag, "--report", str(path)]) == 0
    _check_page(path, "report-rosbag", ["sphere", "coverage", "magnitude", "dip", "residual", "ellipse",
                                        "tilt-error"])


def test_harness_catches_external_requests_and_console_errors(tmp_path):
    chromium_path()
    page = tmp_path / "bad.html"
    page.write_text('<html><body><img src="http://example.invalid/x.png">'
                    '<script>console.error("boom")</script></body></html>')
    with open_page(page) as b:
        b.page.wait_for_load_state("load")
        assert any("example.invalid" in u for u in b.external_requests)
        assert "boom" in b.console_errors


def _bands(path) -> dict:
    """Per drawn figure: the purple (heading_flags 1) bands' [x0, x1] and the legend names, as the browser has them."""
    with open_page(path) as b:
        b.page.wait_for_selector("body[data-rendered]")
        got = b.page.evaluate("""() => Object.fromEntries([...document.querySelectorAll('div.plot')].map(d => [d.id,
            {bands: (d.layout.shapes || []).filter(s => s.fillcolor === '#9467bd').map(s => [s.x0, s.x1]),
             legend: [...d.querySelectorAll('g.legend text.legendtext')].map(e => e.textContent)}]))""")
        assert b.console_errors == [] and b.external_requests == []
    return got


def test_broad01_online_report_marks_the_settling_span(tmp_path, capsys):
    # --filter-mode online: the first 20 s (heading_flags 1) are a purple band with its legend entry on the
    # heading and error figures, and the page's text counts the rows; offline (no flags) none of it is there.
    chromium_path()
    pytest.importorskip("vqf")
    base = shared("broad/01_undisturbed_slow_rotation_A.csv")[:-len(".csv")]
    args = ["heading", base + ".csv", "--gyro", base + "_gyr.csv", "--reference", base + "_truth.csv"]
    on, off = tmp_path / "on.html", tmp_path / "off.html"
    assert main([*args, "-o", str(tmp_path / "on.csv"), "--filter-mode", "online", "--report", str(on)]) == 0
    assert main([*args, "-o", str(tmp_path / "off.csv"), "--report", str(off)]) == 0
    capsys.readouterr()
    _check_page(on, "report-broad01-online", ["heading", "attitude", "error"])
    t = np.genfromtxt(base + ".csv", delimiter=",", skip_header=1, usecols=0)
    k = int((t < 20.0).sum())
    got = _bands(on)
    for name in ("plot-heading", "plot-error"):
        assert got[name]["bands"] == [[0.0, pytest.approx(float(t[k - 1]))]]
        assert "heading_flags 1: filter settling" in got[name]["legend"]
        assert "magnetometer disturbed" in got[name]["legend"]
    assert got["plot-attitude"]["bands"] == [] and "heading_flags 1: filter settling" not in \
        got["plot-attitude"]["legend"]
    html = on.read_text(encoding="utf-8")
    assert f"heading: heading_flags 1: {k} rows, {100 * k / len(t):.1f} % of the samples, 1 span (0.0-20.0 s)" in html
    _check_page(off, "report-broad01-offline", ["heading", "attitude", "error"])
    got = _bands(off)
    assert all(g["bands"] == [] and not any("heading_flags" in n for n in g["legend"]) for g in got.values())
    assert "heading_flags" not in off.read_text(encoding="utf-8")
