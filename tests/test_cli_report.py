"""`calibrate --report/--plot`, `ecompass report CAL.json [FILE]`: the files and what is in them."""
from __future__ import annotations

import json

import numpy as np
import pytest

from ecompass.cli import main
from ecompass.demo import demo_path
from ecompass.figures.calibration import MAX_SPHERE_POINTS

pytest.importorskip("plotly")
pytest.importorskip("matplotlib")
#: The bundled BROAD trial 01 excerpt and its conventions (3559 rows: fast).
DEMO = ["--accel-convention", "specific-force", "--mag-units", "gauss", "--accel-units", "g", "--frame", "z-up"]
PNG = b"\x89PNG\r\n\x1a\n"


def _figures(html: str) -> dict:
    start = html.index('id="ecompass-figures">') + len('id="ecompass-figures">')
    return json.loads(html[start:html.index("</script>", start)])


def test_calibrate_report_and_plot(tmp_path, capsys):
    cal, page, plots = tmp_path / "cal.json", tmp_path / "cal.html", tmp_path / "png"
    assert main(["calibrate", demo_path(), *DEMO, "-o", str(cal), "--report", str(page), "--plot", str(plots)]) == 0
    err = capsys.readouterr().err
    assert f"wrote the report {page}" in err and f"wrote 7 figures to {plots}" in err
    names = sorted(p.name for p in plots.glob("*.png"))
    assert names == ["01-sphere.png", "02-coverage.png", "03-magnitude.png", "04-dip.png", "05-residual.png",
                     "06-tilt-error.png", "07-selection.png"]
    assert all((plots / n).read_bytes()[:8] == PNG and (plots / n).stat().st_size > 10000 for n in names)
    html = page.read_text()
    figs = _figures(html)
    assert list(figs) == ["sphere", "coverage", "magnitude", "dip", "residual", "tilt-error"]
    q = json.loads(cal.read_text())["quality"]
    # the warnings are on the page as the text report writes them
    for r in q["reasons"]:
        assert r["text"].replace("'", "&#x27;") in html
    # every sample, before and after (3559 < MAX_SPHERE_POINTS: none thinned out)
    n3d = sum(len(t["x"]) for t in figs["sphere"]["data"] if t["type"] == "scatter3d")
    assert json.loads(cal.read_text())["samples"] == 3559 < MAX_SPHERE_POINTS
    assert n3d == 2 * 3559


def test_report_of_an_existing_calibration(tmp_path, capsys):
    cal = tmp_path / "cal.json"
    assert main(["calibrate", demo_path(), *DEMO, "-o", str(cal)]) == 0
    assert main(["report", str(cal)]) == 0
    page = tmp_path / "cal.html"
    assert list(_figures(page.read_text())) == ["tilt-error"]
    out = tmp_path / "with-data.html"
    assert main(["report", str(cal), demo_path(), "-o", str(out), "--inclination", "68"]) == 0
    figs = _figures(out.read_text())
    assert list(figs) == ["sphere", "coverage", "magnitude", "dip", "residual", "tilt-error"]
    # the expected inclination is drawn on the dip histogram
    assert any(s.get("x0") == 68.0 for s in figs["dip"]["layout"]["shapes"])
    capsys.readouterr()
    assert main(["report", str(cal), "-o", str(cal)]) == 2
    assert "cal.json" in capsys.readouterr().err
    assert json.loads(cal.read_text())["format"] == "ecompass-calibration"


def test_refused_calibration_report_has_the_reasons(tmp_path, capsys):
    # a ring: one level turn cannot determine a 3-D model
    a = np.radians(np.arange(0, 60, 0.5))
    rows = ["ax,ay,az,mx,my,mz"] + [f"0,0,1,{0.25 * np.cos(x):.5f},{0.25 * np.sin(x):.5f},0.4" for x in a]
    csv = tmp_path / "arc.csv"
    csv.write_text("\n".join(rows) + "\n")
    page = tmp_path / "r.html"
    assert main(["calibrate", str(csv), "--accel-convention", "gravity", "--report", str(page)]) == 2
    err = capsys.readouterr().err
    html = page.read_text()
    reasons = [ln[4:] for ln in err.splitlines() if ln.startswith("  - ")]
    assert reasons and all(r.replace("'", "&#x27;") in html for r in reasons)
    assert "calibration refused" in html
    assert list(_figures(html)) == ["sphere", "magnitude"]


def test_report_keeps_an_existing_default_page_unless_told(tmp_path, capsys):
    cal = tmp_path / "cal.json"
    assert main(["calibrate", demo_path(), *DEMO, "-o", str(cal)]) == 0
    page = tmp_path / "cal.html"
    page.write_text("my own notes")
    capsys.readouterr()
    assert main(["report", str(cal)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "cal.html exists" in err and "--force" in err and "-o" in err
    assert page.read_text() == "my own notes"
    assert main(["report", str(cal), "--force"]) == 0
    assert "ecompass-figures" in page.read_text()
    assert main(["report", str(cal), "-o", str(page)]) == 0        # a name typed by the user is written


def test_report_with_data_of_a_forward_calibration(tmp_path, capsys):
    """The recorded maps carry the calibration's --forward: the report applies it once, not twice."""
    cal = tmp_path / "cal.json"
    assert main(["calibrate", demo_path(), *DEMO, "--forward", "z", "-o", str(cal)]) == 0
    capsys.readouterr()
    assert main(["report", str(cal), demo_path(), "-o", str(tmp_path / "r.html")]) == 0
    err = capsys.readouterr().err
    assert "axis maps x,y,z / x,y,z become z,y,-x / z,y,-x" in err


def test_outputs_get_the_usual_mode_from_the_umask(tmp_path):
    """Reports, PNG figures and the calibration file are readable by others under umask 022 (mkstemp makes 0600)."""
    import os
    import stat

    pytest.importorskip("plotly")
    pytest.importorskip("matplotlib")
    old = os.umask(0o022)
    try:
        cal, page, plots = tmp_path / "cal.json", tmp_path / "cal-report.html", tmp_path / "png"
        assert main(["calibrate", demo_path(), *DEMO, "-o", str(cal), "--report", str(page), "--plot", str(plots)]) == 0
        assert main(["report", str(cal), "-o", str(tmp_path / "again.html")]) == 0
    finally:
        os.umask(old)
    made = [cal, page, tmp_path / "again.html", *plots.glob("*.png")]
    assert len(made) > 5
    assert {p.name: stat.S_IMODE(p.stat().st_mode) for p in made} == {p.name: 0o644 for p in made}
