"""End-to-end on the real logs with no convention flags: the readers supply them."""
import json

import numpy as np

from conftest import shared
from ecompass.cli import main


def test_ros_bag_calibrates_2d_and_heading_follows_the_mag_samples(tmp_path, capsys):
    bag = shared("ros1/phidgets_imu_upside_down.bag")
    cal = tmp_path / "ros.json"
    assert main(["calibrate", bag, "-o", str(cal)]) == 0
    out = capsys.readouterr().out
    assert "model: 2d" in out and "incomplete azimuth coverage" in out
    d = json.loads(cal.read_text())
    assert d["conventions"]["frame"] == "z-up" and d["conventions"]["accel_convention"] == "specific-force"
    assert np.allclose(d["offset"][:2], [0.060, 0.204], atol=0.025)
    h = tmp_path / "h.csv"
    assert main(["heading", bag, "--cal", str(cal), "-o", str(h)]) == 0
    rows = np.genfromtxt(h, delimiter=",", names=True)
    assert rows["t"][0] == 0.0 and np.all(np.diff(rows["t"]) > 0)
    # Upside down: roll near 180 deg, and the heading is defined on every kept row.
    assert np.all(np.abs(np.abs(rows["roll_deg"]) - 180.0) < 15.0)
    assert np.isfinite(rows["heading_deg"]).all()
    # The recording sweeps about 250 deg of azimuth; the calibrated heading must too.
    span = np.ptp(np.unwrap(np.radians(rows["heading_deg"])))
    assert np.degrees(span) > 180


def test_ulog_is_refused_for_coverage_without_flags(tmp_path, capsys):
    ulg = shared("px4/sample.ulg")
    cal = tmp_path / "px4.json"
    assert main(["calibrate", ulg, "-o", str(cal)]) == 2
    err = capsys.readouterr().err
    assert "coverage" in err and "no calibration written" in err
    assert not cal.exists()
