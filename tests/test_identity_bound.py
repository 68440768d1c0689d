"""The expected heading error of the identity calibration (model ``none``) is never the zero of "no parameters".

The identity is as good as the data's resolution of an offset: the offset fit's parameter uncertainty
is added, and, where that fit is not even determined, its heading difference to the raw readings too.
"""
import json
import subprocess
import sys
from importlib import resources

import numpy as np
import pytest

from ecompass.apply import apply_calibration
from ecompass.fit import CalibrationRefused, fit_calibration
from ecompass.fit import simulate as sim
from ecompass.heading import heading_deg


def _true_rms_deg(truth, b, m, tilt_deg=30.0, n=4000, seed=99):
    """RMS heading error of the calibration (b, m) over noise-free samples tilted up to ``tilt_deg``."""
    rng = np.random.default_rng(seed)
    rot = sim.attitudes_tilt(n, rng, tilt_deg)
    down, raw, _ = sim.samples(rot, truth, rng, 0.0, 0.0)
    e = (heading_deg(down, apply_calibration(raw, b, m)) - sim.true_heading_deg(rot) + 180) % 360 - 180
    return float(np.sqrt(np.mean(e ** 2)))


def test_identity_error_covers_an_offset_the_data_cannot_resolve():
    # An ideal sensor but for a small offset, seen in 40 samples: the fit often keeps the identity. The stated
    # error is a 1-sigma figure, so it is judged over a fixed set of seeds, not per draw: one draw can reach
    # 3x (a random search found 3.1x), while the RMS ratio over many stays near 1.
    ratios = []
    for seed in range(0, 300, 5):
        rng = np.random.default_rng(seed)
        truth = sim.Truth(rng.normal(0.0, 0.01, 3), np.eye(3), np.eye(3), 0.5, 60.0)
        rot = sim.attitudes_sphere(40, rng)
        down, raw, _ = sim.samples(rot, truth, rng, 0.01, 0.003, 0.0, (0.1, 1.0))
        try:
            res = fit_calibration(down, raw, model="auto")
        except CalibrationRefused:
            continue
        if res.model != "none":
            continue
        d = res.details
        assert d["identity_bound"]["from"] == "offset"
        assert d["heading_error_level_deg"] >= d["candidates"]["offset"]["heading_error_level_deg"] - 1e-12
        assert d["heading_error_30deg_deg"] >= d["candidates"]["offset"]["heading_error_30deg_deg"] - 1e-12
        ratios.append(_true_rms_deg(truth, res.offset, res.matrix) / d["heading_error_30deg_deg"])
    ratios = np.array(ratios)
    assert ratios.size >= 20                           # the identity is kept often enough to judge it
    assert np.sqrt(np.mean(ratios ** 2)) < 1.5         # measured 1.26 (median 1.14, worst 2.39 of 31)
    assert ratios.max() < 3.0


def test_identity_of_a_well_covered_calibrated_sensor_stays_small():
    rng = np.random.default_rng(3)
    truth = sim.Truth(np.zeros(3), np.eye(3), np.eye(3), 0.5, 60.0)
    down, raw, _ = sim.samples(sim.attitudes_sphere(3000, rng), truth, rng, 0.002, 0.003, 0.0, (0.1, 1.0))
    res = fit_calibration(down, raw, model="auto")
    assert res.model == "none"
    b = res.details["identity_bound"]
    assert b["determined"] and 0.0 < res.details["heading_error_30deg_deg"] < 0.5


def _demo_rows(tmp_path, every):
    text = resources.files("ecompass").joinpath("data/broad_01_demo.csv").read_text().splitlines()
    head = next(i for i, line in enumerate(text) if line.startswith("t,"))
    path = tmp_path / f"every{every}.csv"
    path.write_text("\n".join([text[head]] + text[head + 1::every]) + "\n")
    return path


def test_forty_real_samples_are_not_called_calibrated(tmp_path):
    # 40 rows of the bundled BROAD recording: too few to determine an offset. Before, the identity was
    # reported with 0.00 deg of expected heading error and "they are already calibrated".
    src = _demo_rows(tmp_path, 90)
    out = tmp_path / "cal.json"
    r = subprocess.run([sys.executable, "-m", "ecompass", "calibrate", str(src), "-o", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    cal = json.loads(out.read_text())
    assert cal["model"] == "none"
    bound = cal["details"]["identity_bound"]
    assert bound["determined"] is False
    e = cal["quality"]["expected_heading_error_deg"]
    assert e["level"] >= bound["uncertainty_level_deg"] > 1.0
    assert e["tilt30"] > 1.0
    assert "already calibrated" not in r.stdout
    assert "not shown to be right" in r.stdout
    assert "uncertain:" in r.stdout
    assert "offset +/- [0.00000, 0.00000, 0.00000]" not in r.stdout


@pytest.mark.parametrize("every", [90])
def test_live_engine_reports_the_same_bound(tmp_path, every):
    from ecompass.io import read
    from ecompass.live.engine import Engine

    rec = read(_demo_rows(tmp_path, every))
    eng = Engine()
    eng.add(rec.t, rec.accel, rec.gyro, rec.mag)
    st_ = eng.refit()
    assert st_.run is not None and st_.run.calibration.model == "none"
    assert st_.heading_error_deg > 1.0
    assert st_.level is None
