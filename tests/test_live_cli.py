"""``ecompass live`` end to end on the shared recordings (replay) and on stdin."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from conftest import shared
from ecompass.cli import main
from live_device import lines, record_rows

ECOMPASS = [sys.executable, "-m", "ecompass"]


def test_replay_of_a_real_recording_writes_a_calibration(tmp_path):
    src = shared("broad/01_undisturbed_slow_rotation_A.csv")
    out, rec = tmp_path / "cal.json", tmp_path / "rec.csv"
    r = subprocess.run(ECOMPASS + ["live", f"replay:{src}@0", "-o", str(out), "--record", str(rec), "--no-terminal"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    n = len(np.loadtxt(src, delimiter=",", skiprows=1, usecols=0))
    assert record_rows(rec) == n
    assert f"{n} samples received" in r.stderr
    cal = json.loads(out.read_text())
    assert cal["quality"]["expected_heading_error_deg"]["tilt30"] is not None
    assert "wrote" in r.stdout and "expected heading error" in r.stdout


def test_stdin_with_until_stops_by_itself(tmp_path):
    out = tmp_path / "cal.json"
    text = "".join(lines(2000, 200, ending="\n"))
    r = subprocess.run(ECOMPASS + ["live", "-", "-o", str(out), "--until", "good", "--no-terminal"],
                       input=text, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "level good reached" in r.stderr or "end of the stream" in r.stderr
    cal = json.loads(out.read_text())
    assert cal["quality"]["expected_heading_error_deg"]["tilt30"] <= 2.0


def test_stdin_garbage_only_writes_nothing(tmp_path):
    out = tmp_path / "cal.json"
    r = subprocess.run(ECOMPASS + ["live", "-", "-o", str(out), "--no-terminal"], input="hello\nworld\n" * 20,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "nothing to calibrate" in r.stderr and not out.exists()
    assert "Traceback" not in r.stderr


def test_until_needs_an_output(capsys):
    assert main(["live", "-", "--until", "good"]) == 2
    err = capsys.readouterr().err
    assert "--until" in err and len(err.strip().splitlines()) == 1


def test_live_takes_forward_into_the_calibration(tmp_path):
    """``--forward`` is not accepted and then ignored: the live calibration records it."""
    src = shared("broad/01_undisturbed_slow_rotation_A.csv")
    out = tmp_path / "cal.json"
    r = subprocess.run(ECOMPASS + ["live", f"replay:{src}@0", "--forward", "z", "-o", str(out), "--no-terminal"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    conv = json.loads(out.read_text())["conventions"]
    assert conv["forward"] == "z" and conv["mag_axes"] == "z,y,-x"
