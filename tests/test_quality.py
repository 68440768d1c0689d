"""The quality report: coverage, dip spread, uncertainty, named reasons."""
import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ecompass import calfile
from ecompass.calfile import Calibration
from ecompass.conventions import Conventions
from ecompass.fit import fit_calibration
from ecompass.fit import simulate as sim
from ecompass.quality import angle_coverage_deg, motion_hints, rotation_coverage


def data(rot, seed=0, soft=0.05):
    rng = np.random.default_rng(seed)
    truth = sim.Truth(np.array([0.08, -0.05, 0.12]), sim.soft_iron(soft, seed), np.eye(3), 0.5, 60.0)
    down, raw, _ = sim.samples(rot, truth, rng)
    return truth, down, raw


def test_angle_coverage_counts_bins_with_enough_samples():
    a = np.radians(np.linspace(0, 89.9, 9000))
    assert angle_coverage_deg(a) == 90.0
    # A handful of samples swung out by a jolt is not coverage.
    b = np.concatenate([a, np.radians([200.0, 201.0])])
    assert angle_coverage_deg(b) == 90.0


def test_rotation_coverage_names_the_missing_motion():
    rng = np.random.default_rng(1)
    n = 3000
    # Turns and roll, but no pitch.
    rot = Rotation.from_euler("ZYX", np.column_stack([rng.uniform(0, 360, n), np.zeros(n),
                                                     rng.uniform(-80, 80, n)]), degrees=True)
    truth, down, raw = data(rot)
    cal = (raw - truth.offset) @ truth.matrix.T
    rc = rotation_coverage(down, cal)
    assert rc["x"] > 150 and rc["y"] <= 15 and rc["vertical"] > 350
    hints = motion_hints(rc)
    assert len(hints) == 1
    assert hints[0].startswith("no rotation about the y axis") and hints[0].endswith("tilt the nose up and down")


def test_report_of_full_sphere_has_the_numbers_and_no_warning():
    _, down, raw = data(sim.attitudes_sphere(2000, np.random.default_rng(2)), 2)
    res = fit_calibration(down, raw)
    q = res.quality
    assert q["coverage_pct"] > 95
    assert q["residual_after_pct"] < 0.5 < q["residual_before_pct"]
    assert q["dip_deg"] == pytest.approx(60.0, abs=0.1)
    assert q["dip_spread_deg"] < 0.5
    assert 0 < q["expected_heading_error_deg"]["level"] < 0.1
    assert all(r["severity"] == "info" for r in q["reasons"])
    text = "\n".join(q["report_lines"])
    for word in ("coverage:", "dip angle:", "parameter uncertainty", "expected heading error", "rejected:"):
        assert word in text


def test_partial_coverage_is_named_but_still_calibrated():
    rot = sim.attitudes_tilt(2000, np.random.default_rng(3), 30.0)
    _, down, raw = data(rot, 3)
    res = fit_calibration(down, raw)
    cov = [r for r in res.quality["reasons"] if r["code"] == "coverage"]
    assert cov and "coverage" in cov[0]["text"] and "%" in cov[0]["text"]
    assert res.quality["coverage_pct"] < 60


def test_quality_goes_into_the_calibration_file():
    _, down, raw = data(sim.attitudes_sphere(1000, np.random.default_rng(4)), 4)
    res = fit_calibration(down, raw)
    cal = Calibration(res.offset, res.matrix, res.model, Conventions(), res.field_strength, res.residual_pct,
                      res.samples, quality=res.quality, extra=res.details)
    d = json.loads(calfile.dumps(cal))
    assert d["quality"]["report_lines"] == res.quality["report_lines"]
    assert d["quality"]["expected_heading_error_deg"]["tilt30"] > 0
    assert calfile.from_dict(d).quality["coverage_pct"] == res.quality["coverage_pct"]
