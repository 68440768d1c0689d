"""End-to-end: `ecompass calibrate` on the real recordings and on a written synthetic file."""
import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import shared
from ecompass.cli import main
from ecompass.fit import simulate as sim

BROAD01 = "broad/01_undisturbed_slow_rotation_A.csv"
BROAD32 = "broad/32_disturbed_attached_magnet_1cm.csv"
SF = ["--accel-convention", "specific-force"]


def test_broad01_full_sphere(tmp_path, capsys):
    cal = tmp_path / "cal.json"
    assert main(["calibrate", shared(BROAD01), *SF, "--verbose", "-o", str(cal)]) == 0
    out = capsys.readouterr().out
    for word in ("coverage:", "dip angle:", "expected heading error", "residual:", "selection:"):
        assert word in out
    d = json.loads(cal.read_text())
    assert d["model"] in ("offset", "diagonal", "full")
    q = d["quality"]
    assert q["coverage_pct"] > 60 and q["residual_after_pct"] < q["residual_before_pct"]
    assert q["report_lines"] and q["segment_used"] == 1 and len(q["segments"]) == 1
    # Real data where the rotation does not help: it is left out, and the report says so.
    assert not d["details"]["aligned"]
    assert "left out" in out


def test_broad32_finds_the_magnet_and_calibrates_on_the_chosen_segment(tmp_path, capsys):
    cal = tmp_path / "cal.json"
    assert main(["calibrate", shared(BROAD32), *SF, "-o", str(cal)]) == 0
    out = capsys.readouterr().out
    assert "step change" in out and "segments: segment 2:" in out
    d = json.loads(cal.read_text())
    segs = d["quality"]["segments"]
    assert len(segs) == 3 and [s["state"] for s in segs] == ["A", "B", "A"]
    assert abs(segs[1]["t_start"] - 38.1) < 1.0 and abs(segs[1]["t_end"] - 95.4) < 1.5
    assert d["quality"]["segment_used"] == 3                    # the longest
    assert np.all(np.abs(d["offset"]) < 0.03)                    # the manufacturer's calibration holds
    cal2 = tmp_path / "magnet.json"
    assert main(["calibrate", shared(BROAD32), *SF, "--segment", "2", "-o", str(cal2)]) == 0
    d2 = json.loads(cal2.read_text())
    # DATA.md: offset during the magnet interval, from the reference, about (-0.066, -0.013, +0.578) G
    assert np.allclose(d2["offset"], [-0.066, -0.013, 0.578], atol=0.015)


@pytest.mark.parametrize("rel,extra", [("px4/sample_ulg.csv", ["--frame", "z-down"]), ("px4/sample.ulg", [])])
def test_px4_coverage_is_refused_with_reasons(tmp_path, rel, extra):
    path = shared(rel)
    cal = tmp_path / "cal.json"
    args = ["calibrate", path, "-o", str(cal)] + (SF + extra if rel.endswith(".csv") else [])
    r = subprocess.run([sys.executable, "-m", "ecompass", *args], capture_output=True, text=True)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert not cal.exists()
    reasons = [ln for ln in r.stderr.splitlines() if ln.startswith("  - ")]
    assert reasons and any("coverage" in ln for ln in reasons)
    assert any("turn it through a full circle" in ln for ln in reasons)
    assert "no calibration written" in r.stderr


def test_ros_upside_down_board_gets_2d_with_incomplete_azimuth(tmp_path, capsys):
    path = shared("ros1/phidgets_upside_down.csv")
    cal = tmp_path / "cal.json"
    assert main(["calibrate", path, *SF, "--frame", "z-up", "-o", str(cal)]) == 0
    out = capsys.readouterr().out
    assert "model: 2d" in out and "incomplete azimuth coverage" in out
    d = json.loads(cal.read_text())
    # DATA.md: the raw horizontal circle's centre is about (0.060, 0.204) G.
    assert np.allclose(d["offset"][:2], [0.060, 0.204], atol=0.025)
    assert main(["calibrate", path, *SF, "--frame", "z-up", "--model", "note-2d"]) == 0
    assert "model: note-2d" in capsys.readouterr().out


def test_segment_out_of_range_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ecompass", "calibrate", shared(BROAD01), *SF, "--segment", "4"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--segment 4" in r.stderr


def test_synthetic_microtesla_file_through_the_cli(tmp_path, capsys):
    rng = np.random.default_rng(0)
    truth = sim.Truth(np.array([0.08, -0.05, 0.12]), sim.soft_iron(0.05, 0), sim.rotation_deg(3.0, 0), 0.5, 60.0)
    down, raw, _ = sim.samples(sim.attitudes_sphere(1500, rng), truth, rng)
    p = tmp_path / "ut.csv"
    # Written as a real sensor would: specific force, field in uT.
    np.savetxt(p, np.column_stack([-down, raw * 100.0]), delimiter=",", header="ax,ay,az,mx,my,mz", comments="")
    cal = tmp_path / "cal.json"
    assert main(["calibrate", str(p), *SF, "-o", str(cal)]) == 0
    out = capsys.readouterr().out
    assert "detected ut" in out
    d = json.loads(cal.read_text())
    assert d["model"] == "full" and d["details"]["aligned"]
    assert np.allclose(d["offset"], truth.offset, atol=2e-3)      # Gauss after unit conversion
    assert abs(d["details"]["alignment_deg"] - 3.0) < 0.2
