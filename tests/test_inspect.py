"""``ecompass inspect``: units, sign, axis mapping and handedness recovered from chip-like files made of real data."""
from __future__ import annotations

import json
import shlex

import numpy as np
import pytest
from conftest import shared

from ecompass.cli import main
from ecompass.conventions import format_axes, parse_axes, signed_permutations
from ecompass.evaluate import wrap180
from ecompass.inspect import axis_search, inspect_file

STEP = 4        # every 4th BROAD row keeps the tests fast


@pytest.fixture(scope="module")
def broad():
    c = np.loadtxt(shared("broad/01_undisturbed_slow_rotation_A.csv"), delimiter=",", skiprows=1)[::STEP]
    g = np.loadtxt(shared("broad/01_undisturbed_slow_rotation_A_gyr.csv"), delimiter=",", skiprows=1)[::STEP]
    return c[:, 0], c[:, 1:4], c[:, 4:7], g[:, 1:4]


def chip_file(path, broad, mag_axes="y,x,-z", mag_scale=100.0, accel_sign=-1.0, accel_scale=9.80665,
              gyro=True, reflect=False):
    """Write real BROAD data the way a chip would give it.

    ``mag_axes`` is the mapping inspect must find (body = P @ file), so the
    file holds ``P^T @ body``; the field is scaled to other units
    (``mag_scale`` per Gauss), the accelerometer to another sign and units.
    ``reflect`` flips y of every sensor: a left-handed frame.
    """
    t, a, m, g = broad
    p = parse_axes(mag_axes)
    f = np.diag([1.0, -1.0, 1.0]) if reflect else np.eye(3)
    a, m, g = a @ f.T, m @ f.T, g @ f.T
    mf = (m @ p) * mag_scale                      # rows: file = P^T body
    af = accel_sign * a * accel_scale
    cols = [t, af, mf] + ([g] if gyro else [])
    names = "t,ax,ay,az,mx,my,mz" + (",gx,gy,gz" if gyro else "")
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=names, comments="", fmt="%.7g")
    return str(path)


def _inspect_json(capsys, path, *extra):
    assert main(["inspect", path, "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def test_mpu9250_like_file(tmp_path, broad, capsys):
    # AK8963 against the MPU-9250 accelerometer: x and y swapped, z inverted; uT; gravity sign; m/s^2.
    p = chip_file(tmp_path / "mpu9250.csv", broad)
    out = _inspect_json(capsys, p)
    for key in ("format", "mag_units", "accel_convention", "mag_axes", "rates_hz", "coverage_pct"):
        assert key in out
    assert out["format"] == "csv"
    assert out["mag_units"] == "ut"
    assert out["accel_units"] == "m/s2"
    assert out["accel_convention"] == "gravity"
    assert out["mag_axes"] == "y,x,-z"
    assert not out["mag_axes_ambiguous"]
    ranking = out["mag_axes_ranking"]
    assert ranking[0]["axes"] == "y,x,-z" and ranking[1]["spread_deg"] > 3 * ranking[0]["spread_deg"]
    assert out["handedness"]["checked"] and out["handedness"]["ok"]
    assert out["rates_hz"]["mag"] == pytest.approx(285.714 / STEP, rel=1e-3)
    # The heading coverage as calibrate counts it: quasi-static samples, here with the file's gyro (140 deg;
    # all rows, moving ones included, swept 360); tests/test_coverage_numbers.py checks the two agree.
    assert out["coverage_pct"] > 60 and 90 <= out["azimuth_coverage_deg"] < 360
    assert 0.40 < out["field_strength_gauss"] < 0.47
    assert out["dip_deg"] == pytest.approx(70, abs=3)


@pytest.mark.parametrize("axes,scale,sign,units,conv", [
    ("z,-x,-y", 1e5, 1.0, "nt", "specific-force"),     # a rotation
    ("-y,x,z", 1.0, 1.0, "gauss", "specific-force"),    # 90 deg about z
    ("x,-y,-z", 100.0, -1.0, "ut", "gravity"),          # 180 deg about x
])
def test_other_mappings_units_and_signs_without_a_gyro(tmp_path, broad, axes, scale, sign, units, conv):
    p = chip_file(tmp_path / "chip.csv", broad, mag_axes=axes, mag_scale=scale, accel_sign=sign,
                  accel_scale=1.0, gyro=False)
    r = inspect_file(p)
    assert (r.mag_axes, r.mag_units, r.accel_convention, r.accel_units) == (axes, units, conv, "g")
    assert r.handedness["checked"] is False


def test_suggested_command_reproduces_the_original_heading(tmp_path, broad, capsys):
    orig = tmp_path / "orig.csv"
    t, a, m, g = broad
    np.savetxt(orig, np.column_stack([t, a, m]), delimiter=",", header="t,ax,ay,az,mx,my,mz", comments="",
               fmt="%.7g")
    chip = chip_file(tmp_path / "chip.csv", broad)
    res = inspect_file(chip)
    words = shlex.split(res.suggested_command)
    assert words[:3] == ["ecompass", "calibrate", chip]
    flags = words[3:words.index("-o")]
    assert main(["heading", str(orig), "-o", str(tmp_path / "h0.csv")]) == 0
    # orig has no gyro: compare the per-sample headings (the chip file's gyro would be fused).
    assert main(["heading", chip, *flags, "--fusion", "off", "-o", str(tmp_path / "h1.csv")]) == 0
    capsys.readouterr()
    h0 = np.genfromtxt(tmp_path / "h0.csv", delimiter=",", names=True)
    h1 = np.genfromtxt(tmp_path / "h1.csv", delimiter=",", names=True)
    d = wrap180(h1["heading_deg"] - h0["heading_deg"])
    assert np.nanmax(np.abs(d)) < 0.01
    np.testing.assert_allclose(h1["roll_deg"], h0["roll_deg"], atol=0.01)


def test_left_handed_frame_is_caught_by_the_gyro(tmp_path, broad, capsys):
    # y flipped in every sensor: the gravity-field angle cannot see it, the gyro can.
    p = chip_file(tmp_path / "mirror.csv", broad, mag_axes="x,y,z", mag_scale=1.0, accel_sign=1.0,
                  accel_scale=1.0, reflect=True)
    r = inspect_file(p)
    assert r.handedness["checked"] and r.handedness["ok"] is False
    assert "MIRRORED" in r.handedness["reason"]
    words = shlex.split(r.suggested_command)
    assert "--accel-axes" in words and words[words.index("--accel-axes") + 1] == "x,-y,z"
    assert words[words.index("--mag-axes") + 1] == "x,-y,z"
    # With those flags the frame is right-handed again: the check passes.
    fixed = inspect_file(p, accel_axes="x,-y,z", mag_axes="x,-y,z")
    assert fixed.handedness["ok"] is True


def test_axis_search_ties_p_with_minus_p_and_ranks_the_true_one_first(broad):
    _, a, m, _ = broad
    p = parse_axes("z,x,y")
    ranking = axis_search(a, m @ p)                 # file = P^T body
    assert len(ranking) == len(signed_permutations()) == 48
    best, second = ranking[0], ranking[1]
    assert {format_axes(best[0]), format_axes(second[0])} == {"z,x,y", "-z,-x,-y"}
    assert best[1] == pytest.approx(second[1], rel=1e-9)
    assert ranking[2][1] > 3 * best[1]


def test_px4_log_is_reported_with_its_own_conventions(capsys):
    out = _inspect_json(capsys, shared("px4/sample.ulg"))
    assert out["format"] == "ulog" and out["mag_units"] == "gauss"
    assert out["accel_convention"] == "specific-force" and out["mag_axes"] == "x,y,z"
    assert out["rates_hz"]["accel"] == pytest.approx(248, abs=2) and out["rates_hz"]["mag"] == pytest.approx(98, abs=1)
    assert out["dropped"]["stale"] == 762
    assert out["coverage_pct"] < 15 and out["azimuth_coverage_deg"] < 90
    assert out["tilt"]["spread_deg"] < 30
    assert out["suggested_command"].startswith("ecompass calibrate ")
    assert "--mag-axes" not in out["suggested_command"]


def test_ros_bag_report(capsys):
    assert main(["inspect", shared("ros1/phidgets_imu_upside_down.bag")]) == 0
    text = capsys.readouterr().out
    assert "format: rosbag (ROS1 bag)" in text
    assert "using: accel from /imu/data_raw, mag from /imu/mag" in text
    assert "magnetometer units: tesla" in text and "frame: z-up" in text
    assert "near-level data" in text and "suggested: ecompass calibrate" in text
    r = inspect_file(shared("ros1/phidgets_imu_upside_down.bag"))
    assert r.handedness["ok"] is True
    assert 200 <= r.azimuth_coverage_deg < 360       # back-and-forth turns, never a full circle
    assert r.tilt["roll_deg"][0] > 170 and r.tilt["roll_deg"][1] < 190     # upside down
    # The level-turn circle's centre (the raw hard iron) is found for the coverage.
    assert r.hard_iron_gauss is not None and np.hypot(*r.hard_iron_gauss[:2]) > 0.15


def test_inspect_on_a_broken_file_is_a_one_line_error(tmp_path, capsys):
    p = tmp_path / "bad.ulg"
    p.write_bytes(b"ULog\x01\x12\x35\x01" + bytes(30))
    assert main(["inspect", str(p), "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(p) in err
