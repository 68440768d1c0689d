"""`heading --report/--plot/--reference`: the reference, the comparison gate, the disturbed spans."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import shared
from ecompass import pipeline
from ecompass.cli import main
from ecompass.demo import demo_path
from ecompass.errors import UserError
from ecompass.evaluate import heading_error
from ecompass.figures import data as fd
from ecompass.figures.heading import comparison_gate, from_result, heading_figures, x_elevation_deg
from ecompass.reference import circular_interp, load_reference

DEMO = ["--accel-convention", "specific-force", "--mag-units", "gauss", "--accel-units", "g", "--frame", "z-up"]


def test_circular_interp_known_answers():
    t = np.array([0.0, 1.0, 2.0, 3.0, 10.0, 11.0])
    h = np.array([350.0, 10.0, 20.0, np.nan, 100.0, 110.0])
    got = circular_interp(np.array([0.5, 1.5, -1.0, 6.0, 10.5, 12.0]), t, h)
    assert got[0] == pytest.approx(0.0, abs=1e-9) or got[0] == pytest.approx(360.0)   # across north, not 180
    assert got[1] == pytest.approx(15.0, abs=0.01)
    assert np.isnan(got[2]) and np.isnan(got[5])       # outside the reference
    assert np.isnan(got[3])                            # a gap of 8 s is not bridged
    assert got[4] == pytest.approx(105.0, abs=0.01)


def test_x_elevation_and_gate_known_answers():
    down = np.array([[0, 0, 1.0], [-1.0, 0, 0], [0.5, 0, np.sqrt(0.75)], [0, 0, 1.2]])
    assert x_elevation_deg(down) == pytest.approx([0.0, 90.0, -30.0, 0.0])
    gyro = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 0.5], [0, 0, 0]], float)
    # level and still: compared; +x vertical: not; 30 deg and slow: compared; |a| = 1.2 g: not
    assert comparison_gate(down, gyro).tolist() == [True, False, True, False]


def test_reference_column_and_file(tmp_path):
    t = np.arange(4) * 0.5
    ref = tmp_path / "truth.csv"
    ref.write_text("t,heading_x_deg,other\n0,10,1\n0.5,20,1\n1.0,30,1\n1.5,40,1\n")
    r = load_reference(str(ref), "unused.csv", t)
    assert r.heading_deg == pytest.approx([10, 20, 30, 40]) and r.source.endswith("truth.csv:heading_x_deg")
    assert load_reference(f"{ref}:other", "unused.csv", t).heading_deg == pytest.approx([1, 1, 1, 1])
    data = tmp_path / "data.csv"
    data.write_text("t,ax,ay,az,mx,my,mz,ref\n" + "".join(f"{x},0,0,1,0.2,0,0.4,{370 + x}\n" for x in t))
    assert load_reference("ref", str(data), t).heading_deg == pytest.approx(10 + t)
    with pytest.raises(UserError, match="no column 'nope'"):
        load_reference("nope", str(data), t)
    with pytest.raises(UserError, match="has no column 'missing'"):
        load_reference(f"{ref}:missing", str(data), t)


def test_heading_report_on_the_demo(tmp_path, capsys):
    pytest.importorskip("plotly")
    pytest.importorskip("matplotlib")
    cal, out, page, plots = (tmp_path / n for n in ("cal.json", "h.csv", "h.html", "png"))
    assert main(["calibrate", demo_path(), *DEMO, "-o", str(cal)]) == 0
    assert main(["heading", demo_path(), "--cal", str(cal), "-o", str(out), "--reference", "ref_heading_x_deg",
                 "--report", str(page), "--plot", str(plots)]) == 0
    assert sorted(p.name for p in plots.glob("*.png")) == ["01-heading.png", "02-attitude.png", "03-error.png"]
    html = page.read_text()
    start = html.index('id="ecompass-figures">') + len('id="ecompass-figures">')
    figs = json.loads(html[start:html.index("</script>", start)])
    assert list(figs) == ["heading", "attitude", "error"]
    # the error line on the page is evaluate.heading_error on the gated samples of the written headings
    h = np.genfromtxt(out, delimiter=",", names=True)["heading_deg"]
    raw = np.genfromtxt(demo_path(), delimiter=",", names=True)
    norm, _ = pipeline.load_normalised(demo_path(), accel_convention="specific-force", mag_units="gauss",
                                       accel_units="g", frame="z-up")
    e = heading_error(h, raw["ref_heading_x_deg"], comparison_gate(norm.down, norm.gyro))
    assert e.n > 500
    assert e.line().replace("'", "&#x27;") in html
    capsys.readouterr()
    assert main(["heading", demo_path(), "--cal", str(cal), "-o", str(out), "--reference", "nope",
                 "--report", str(page)]) == 2
    assert "--reference nope" in capsys.readouterr().err
    assert main(["heading", demo_path(), "--cal", str(cal), "-o", str(out), "--reference", "ref_heading_x_deg"]) == 2
    assert "add --report" in capsys.readouterr().err


@pytest.mark.parametrize("spec", ["nope", "{tmp}/truth.csv:missing", "{tmp}/notruth.csv"])
def test_a_bad_reference_is_refused_before_any_work(tmp_path, capsys, spec):
    (tmp_path / "truth.csv").write_text("t,heading_x_deg\n0,1\n1,2\n")
    (tmp_path / "notruth.csv").write_text("t,yaw\n0,1\n")
    spec = spec.format(tmp=tmp_path)
    out, page = tmp_path / "h.csv", tmp_path / "h.html"
    assert main(["heading", demo_path(), *DEMO, "-o", str(out), "--reference", spec, "--report", str(page)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"--reference {spec}" in err and "Traceback" not in err
    assert not out.exists() and not page.exists()       # nothing written: refused before the headings


def test_disturbed_spans_on_broad_32_cover_the_magnet():
    path = shared("broad/32_disturbed_attached_magnet_1cm.csv")
    norm, _ = pipeline.load_normalised(path)
    run = pipeline.calibrate(norm)          # segments 1 and 3: the board without the magnet
    res = pipeline.compute_heading(norm, run.calibration)
    v = from_result(res, norm, run.calibration)
    magnet = (norm.t > 38.1) & (norm.t < 95.4)
    assert v.disturbed[magnet].mean() > 0.5
    assert v.disturbed[~magnet].mean() < 0.02
    spans = fd.spans(v.t, v.disturbed)
    inside = sum(b - a for a, b in spans if a > 37.5 and b < 96.0)
    assert inside / sum(b - a for a, b in spans) > 0.95
    fig = heading_figures(v)[0]
    assert len(fig.panels[0].spans) == min(len(spans), 500)


def test_a_fused_run_draws_both_headings_and_its_own_flags():
    from types import SimpleNamespace

    norm, _ = pipeline.load_normalised(demo_path(), accel_convention="specific-force", mag_units="gauss",
                                       accel_units="g", frame="z-up")
    n = len(norm.t)
    flags = np.zeros(n, bool)
    flags[100:200] = True
    per = pipeline.compute_heading(norm, None)
    run = SimpleNamespace(t=norm.t, heading_deg=(per.heading_deg + 1.0) % 360, roll_deg=per.roll_deg,
                          pitch_deg=per.pitch_deg, method="vqf-offline", static_heading_deg=per.heading_deg,
                          mag_disturbed=flags)
    v = from_result(run, norm)
    fig = heading_figures(v)[0]
    names = [t.name for t in fig.panels[0].traces]
    assert names == ["per-sample (accelerometer + magnetometer)", "heading (vqf-offline)"]
    assert fig.panels[0].spans == [(float(norm.t[100]), float(norm.t[199]), "#ff7f0e", "magnetometer disturbed")]


def test_heading_flags_are_drawn_and_nothing_else_changes():
    # BROAD 01 fused online: its first 20 s carry heading_flags 1. The figures with the flags are those without
    # them plus the purple bands (heading, error over time), their notes and the caption's last sentence.
    pytest.importorskip("vqf")
    from dataclasses import replace

    from ecompass.figures.plotly_json import to_plotly
    from ecompass.heading_run import heading_of_file

    base = shared("broad/01_undisturbed_slow_rotation_A.csv")[:-len(".csv")]
    run, norm, _ = heading_of_file(base + ".csv", gyro_path=base + "_gyr.csv", mode="online")
    ref = load_reference(base + "_truth.csv", base + ".csv", run.t)
    v = from_result(run, norm, reference=ref)
    t = np.genfromtxt(base + ".csv", delimiter=",", skip_header=1, usecols=0)
    assert v.flags is not None and np.array_equal(v.flags, np.where(t < 20.0, 1, 0))
    flagged, plain = heading_figures(v), heading_figures(replace(v, flags=None))
    assert [f.name for f in flagged] == [f.name for f in plain] == ["heading", "attitude", "error"]
    band = [(float(t[0]), float(t[t < 20.0][-1]), "#9467bd", "heading_flags 1: filter settling")]
    for f, g in zip(flagged, plain):
        new = [s for s in f.panels[0].spans if s not in g.panels[0].spans]
        assert new == (band if f.name in ("heading", "error") else [])
        assert [s for s in f.panels[0].spans if s[2] != "#9467bd"] == g.panels[0].spans
        # drawn alike but for the bands and their legend entry
        pf, pg = to_plotly(f), to_plotly(g)
        pf["data"] = [d for d in pf["data"] if not str(d.get("name")).startswith("heading_flags")]
        pf["layout"]["shapes"] = [s for s in pf["layout"]["shapes"] if s.get("fillcolor") != "#9467bd"]
        assert json.dumps(pf, sort_keys=True) == json.dumps(pg, sort_keys=True)
        if f.name != "attitude":
            assert len(to_plotly(f)["data"]) == len(pg["data"]) + 1
        extra = f.caption[len(g.caption):]
        assert f.caption.startswith(g.caption) and extra == ("" if f.name == "attitude" else
                                                            " Purple bands mark heading_flags 1 (filter settling): "
                                                            "rows whose fused heading may be less right than "
                                                            "the rest.")
        assert [n for n in f.notes if "heading_flags" not in n] == g.notes
    assert [n for n in flagged[0].notes if "heading_flags" in n] == [
        f"heading_flags 1: {int((t < 20).sum())} rows, {100 * np.mean(t < 20):.1f} % of the samples, 1 span "
        f"(0.0-20.0 s): the online filter still settling (first 20 s after its start or a restart after a time gap)"]
    assert not any("heading_flags" in n for f in plain for n in [f.caption, *f.notes])
    # the error note: the flagged rows' RMS against the offset of all compared rows
    e = ((v.heading_deg - v.reference_deg + 180) % 360) - 180
    stats = heading_error(v.heading_deg, v.reference_deg, v.gate)
    on = v.gate & np.isfinite(e) & (t < 20)
    rms = np.sqrt(np.mean((((e[on] - stats.offset) + 180) % 360 - 180) ** 2))
    assert f"heading_flags 1 (filter settling): {on.sum()} compared samples, RMS {rms:.2f} deg" in flagged[2].notes[-1]


def test_gyro_held_rows_get_their_own_band():
    from types import SimpleNamespace

    norm, _ = pipeline.load_normalised(demo_path(), accel_convention="specific-force", mag_units="gauss",
                                       accel_units="g", frame="z-up")
    n = len(norm.t)
    flags = np.zeros(n, np.uint8)
    flags[:50] = 3                   # settling and held
    flags[50:300] = 1
    flags[n - 10:] = 2
    per = pipeline.compute_heading(norm, None)
    run = SimpleNamespace(t=norm.t, heading_deg=per.heading_deg, roll_deg=per.roll_deg, pitch_deg=per.pitch_deg,
                          method="vqf-online", static_heading_deg=per.heading_deg,
                          mag_disturbed=np.zeros(n, bool), flags=flags)
    fig = heading_figures(from_result(run, norm))[0]
    t = [float(x) for x in norm.t]
    assert fig.panels[0].spans == [(t[0], t[299], "#9467bd", "heading_flags 1: filter settling"),
                                   (t[0], t[49], "#17becf", "heading_flags 2: gyro held"),
                                   (t[n - 10], t[n - 1], "#17becf", "heading_flags 2: gyro held")]
    assert fig.caption.endswith("Purple bands mark heading_flags 1 (filter settling); cyan bands mark "
                                "heading_flags 2 (gyro held): rows whose fused heading may be less right than "
                                "the rest.")
    assert [n_.split(",")[0] for n_ in fig.notes[1:]] == ["heading_flags 1: 300 rows", "heading_flags 2: 60 rows"]
    assert "2 spans" in fig.notes[2]
