"""heading --cal: the calibration and the data agree, or the tool refuses (issue 8, section 1)."""
import dataclasses
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import shared
from ecompass import io
from ecompass.calfile import Calibration
from ecompass.cli import main
from ecompass.consistency import FIELD_REFUSE_RATIO, calibration_in_axes, check_applied
from ecompass.conventions import Conventions, format_axes, parse_axes, signed_permutations
from ecompass.errors import UserError
from ecompass.heading import heading_deg

BROAD01 = "broad/01_undisturbed_slow_rotation_A.csv"
ROS_CSV = "ros1/phidgets_upside_down.csv"
ROS_BAG = "ros1/phidgets_imu_upside_down.bag"


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "ecompass", *args], capture_output=True, text=True)


def headings(path):
    return np.genfromtxt(path, delimiter=",", names=True)["heading_deg"]


def circ_rms(a, b):
    d = (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d ** 2)))


def write_copy(src, dst, mag_factor=1.0, step=4):
    """A thinned CSV copy of a recording with the magnetometer scaled (another unit)."""
    rec = io.read(src)
    rows = slice(None, None, step)
    cols = np.column_stack([rec.t[rows], rec.accel[rows], rec.mag[rows] * mag_factor])
    np.savetxt(dst, cols, delimiter=",", header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
    return str(dst)


@pytest.fixture(scope="module")
def broad(tmp_path_factory):
    d = tmp_path_factory.mktemp("broad")
    gauss = write_copy(shared(BROAD01), d / "g.csv")
    ut = write_copy(shared(BROAD01), d / "ut.csv", 100.0)
    cal_g, cal_ut = str(d / "g.json"), str(d / "ut.json")
    assert main(["calibrate", gauss, "-o", cal_g]) == 0
    assert main(["calibrate", ut, "-o", cal_ut]) == 0
    return d, gauss, ut, cal_g, cal_ut


def test_ut_calibration_on_gauss_original_matches_direct(broad, capsys):
    d, gauss, ut, cal_g, cal_ut = broad
    capsys.readouterr()
    assert main(["heading", gauss, "--cal", cal_g, "-o", str(d / "direct.csv")]) == 0
    assert main(["heading", gauss, "--cal", cal_ut, "-o", str(d / "cross.csv")]) == 0
    err = capsys.readouterr().err
    assert "this file reads as gauss" in err and "fitted on ut data" in err
    assert circ_rms(headings(d / "direct.csv"), headings(d / "cross.csv")) < 1.0


def test_wrong_mag_units_at_heading_time_refused_naming_the_right_ones(broad, tmp_path):
    d, gauss, ut, cal_g, cal_ut = broad
    out = tmp_path / "h.csv"
    r = run_cli("heading", gauss, "--cal", cal_g, "--mag-units", "ut", "-o", str(out))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "probably in gauss, not ut: give --mag-units gauss" in r.stderr
    assert not out.exists()


def test_wrong_accel_sign_at_heading_time_refused(broad, tmp_path):
    d, gauss, ut, cal_g, cal_ut = broad
    r = run_cli("heading", gauss, "--cal", cal_g, "--accel-convention", "gravity", "-o", str(tmp_path / "h.csv"))
    assert r.returncode == 2 and "the field dips" in r.stderr and "--accel-convention" in r.stderr


def test_mag_map_alone_differs_from_calibration_refused(broad, tmp_path):
    d, gauss, ut, cal_g, cal_ut = broad
    r = run_cli("heading", gauss, "--cal", cal_g, "--mag-axes", "y,x,-z", "-o", str(tmp_path / "h.csv"))
    assert r.returncode == 2 and "different relation" in r.stderr


def test_both_maps_turned_alike_transform_the_calibration(broad, capsys):
    d, gauss, ut, cal_g, cal_ut = broad
    out = d / "turned.csv"
    assert main(["heading", gauss, "--cal", cal_g, "-o", str(d / "direct2.csv")]) == 0
    assert main(["heading", gauss, "--cal", cal_g, "--accel-axes=-y,x,z", "--mag-axes=-y,x,z",
                 "-o", str(out)]) == 0
    assert "turned exactly" in capsys.readouterr().err
    # Recompute directly: the same data with the same maps, calibrated by turning b and M by hand.
    from ecompass import calfile, pipeline

    cal = calfile.load(cal_g)
    norm, _ = pipeline.load_normalised(gauss, accel_axes="-y,x,z", mag_axes="-y,x,z",
                                       **{k: v for k, v in cal.conventions.to_dict().items()
                                          if k not in ("accel_axes", "mag_axes")})
    q = parse_axes("-y,x,z")
    by_hand = heading_deg(norm.down, (norm.mag - q @ cal.offset) @ (q @ cal.matrix @ q.T).T)
    assert np.nanmax(np.abs(((headings(out) - by_hand) + 180) % 360 - 180)) < 2e-4


def _cal(offset, matrix, accel_axes="x,y,z", mag_axes="x,y,z", fs=0.45):
    return Calibration(offset=np.asarray(offset, float), matrix=np.asarray(matrix, float), model="full",
                       conventions=Conventions(accel_axes=accel_axes, mag_axes=mag_axes), field_strength=fs,
                       residual_pct=1.0, samples=100, quality={"dip_deg": 60.0, "dip_spread_deg": 1.0})


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 47), st.integers(0, 47), st.integers(0, 2 ** 31 - 1))
def test_transform_is_exact_for_every_pair_of_maps(ia, ib, seed):
    """For any maps A and B turned alike, M_B (m_B - b_B) = Q M_A (m_A - b_A) for every sample."""
    perms = signed_permutations()
    rng = np.random.default_rng(seed)
    pa, pb = perms[ia], perms[ib]
    a = rng.normal(size=(3, 3)) * 0.1 + np.eye(3)
    cal = _cal(rng.normal(size=3) * 0.1, a, format_axes(pa), format_axes(pa))
    new, note = calibration_in_axes(cal, format_axes(pb), format_axes(pb))
    raw_file = rng.normal(size=(50, 3))
    m_a, m_b = raw_file @ pa.T, raw_file @ pb.T
    q = pb @ pa.T
    cal_a = (m_a - cal.offset) @ cal.matrix.T
    cal_b = (m_b - new.offset) @ new.matrix.T
    assert np.allclose(cal_b, cal_a @ q.T, atol=1e-12)
    assert (note is None) == (ia == ib)
    assert new.conventions.mag_axes == format_axes(pb)


def test_field_ratio_refuses_and_warns():
    rng = np.random.default_rng(1)
    down = np.tile([0.0, 0.0, 1.0], (200, 1))
    az = rng.uniform(0, 2 * np.pi, 200)
    m = np.column_stack([0.2 * np.cos(az), 0.2 * np.sin(az), np.full(200, 0.2 * np.tan(np.radians(60)))])
    fs = float(np.linalg.norm(m[0]))
    assert check_applied(down, m, _cal(np.zeros(3), np.eye(3), fs=fs), "gauss", "f.csv") == []
    w = check_applied(down, m * 1.3, _cal(np.zeros(3), np.eye(3), fs=fs), "gauss", "f.csv")
    assert len(w) == 1 and "1.3 times" in w[0]
    with pytest.raises(UserError, match="another sensor"):
        check_applied(down, m * (FIELD_REFUSE_RATIO + 0.1), _cal(np.zeros(3), np.eye(3), fs=fs), "gauss", "f.csv")
    with pytest.raises(UserError, match="give --mag-units tesla"):
        check_applied(down, m * 1e-4, _cal(np.zeros(3), np.eye(3), fs=fs), "gauss", "f.csv", mag_raw=m * 1e-4)
    with pytest.raises(UserError, match="dips"):
        check_applied(-down, m, _cal(np.zeros(3), np.eye(3), fs=fs), "gauss", "f.csv")


def test_ros_csv_calibration_on_the_bag_matches_the_bags_own(tmp_path, capsys):
    csv, bag = shared(ROS_CSV), shared(ROS_BAG)
    c_csv, c_bag = str(tmp_path / "csv.json"), str(tmp_path / "bag.json")
    assert main(["calibrate", csv, "-o", c_csv]) == 0
    assert main(["calibrate", bag, "-o", c_bag]) == 0
    capsys.readouterr()
    assert main(["heading", bag, "--cal", c_csv, "-o", str(tmp_path / "a.csv")]) == 0
    assert "the rosbag format's tesla are used" in capsys.readouterr().err
    assert main(["heading", bag, "--cal", c_bag, "-o", str(tmp_path / "b.csv")]) == 0
    a, b = headings(tmp_path / "a.csv"), headings(tmp_path / "b.csv")
    assert np.ptp(a) > 200                       # the heading turns, as the vehicle did
    assert circ_rms(a, b) < 2.0
    # And the other way round: the bag's calibration on the CSV export.
    assert main(["heading", csv, "--cal", c_bag, "-o", str(tmp_path / "c.csv")]) == 0
    assert main(["heading", csv, "--cal", c_csv, "-o", str(tmp_path / "d.csv")]) == 0
    assert circ_rms(headings(tmp_path / "c.csv"), headings(tmp_path / "d.csv")) < 2.0


def test_milligauss_calibration_kept_where_magnitude_cannot_tell(tmp_path, capsys):
    rng = np.random.default_rng(3)
    n = 400
    az = rng.uniform(0, 2 * np.pi, n)
    m = np.column_stack([200 * np.cos(az), 200 * np.sin(az), np.full(n, 350.0)])    # milligauss
    acc = np.tile([0.0, 0.0, -1.0], (n, 1))
    p = tmp_path / "mg.csv"
    np.savetxt(p, np.column_stack([np.arange(n) * 0.01, acc, m]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.6g")
    cal = dataclasses.replace(_cal(np.zeros(3), np.eye(3), fs=float(np.linalg.norm(m[0])) * 1e-3),
                              conventions=Conventions(mag_units="mgauss", accel_convention="specific-force"))
    from ecompass import calfile

    calfile.save(cal, str(tmp_path / "c.json"))
    assert main(["heading", str(p), "--cal", str(tmp_path / "c.json"), "-o", str(tmp_path / "h.csv")]) == 0
    assert "mag-units: mgauss, as in" in capsys.readouterr().err


# ---------------------------------------------------------------- calibrate uses what inspect knows


@pytest.fixture(scope="module")
def icm(tmp_path_factory):
    """BROAD trial 01 with its magnetometer in ICM-20948 axes (x,-y,-z against the accelerometer's)."""
    d = tmp_path_factory.mktemp("icm")
    rec = io.read(shared(BROAD01))
    p = parse_axes("x,-y,-z")                    # its own inverse
    rows = slice(None, None, 4)
    path = d / "icm.csv"
    np.savetxt(path, np.column_stack([rec.t[rows], rec.accel[rows], rec.mag[rows] @ p.T]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
    return d, str(path)


def test_calibrate_without_maps_finds_the_icm_map_and_sign(icm, broad, capsys):
    d, path = icm
    cal = str(d / "icm.json")
    capsys.readouterr()
    assert main(["calibrate", path, "-o", cal]) == 0
    err_out = capsys.readouterr()
    assert "mag-axes: detected x,-y,-z as ecompass inspect does" in err_out.out + err_out.err
    from ecompass import calfile

    c = calfile.load(cal)
    assert c.conventions.mag_axes == "x,-y,-z" and c.conventions.accel_convention == "specific-force"
    assert c.quality["dip_deg"] > 60
    assert c.extra.get("alignment_deg", c.extra.get("alignment_tested_deg", 0.0)) < 5
    # Its headings agree with the calibration of the same data in the original axes.
    _, gauss, _, cal_g, _ = broad
    assert main(["heading", path, "--cal", cal, "-o", str(d / "h_icm.csv")]) == 0
    assert main(["heading", gauss, "--cal", cal_g, "-o", str(d / "h_g.csv")]) == 0
    assert circ_rms(headings(d / "h_icm.csv"), headings(d / "h_g.csv")) < 1.0


def test_calibrate_with_the_wrong_map_is_refused_pointing_to_inspect(icm, tmp_path):
    d, path = icm
    out = tmp_path / "c.json"
    r = run_cli("calibrate", path, "--mag-axes", "x,y,z", "-o", str(out))
    assert r.returncode == 2 and not out.exists()
    assert "ecompass inspect" in r.stderr and "Traceback" not in r.stderr
    assert "dip angle varies by" in r.stderr or "rotation is" in r.stderr


def test_inspect_never_suggests_a_reflection_to_rescue_a_wrong_sign(icm):
    from ecompass.inspect import inspect_file

    d, path = icm
    ins = inspect_file(path, accel_convention="gravity")       # the wrong sign, given
    assert np.linalg.det(parse_axes(ins.mag_axes)) > 0
    assert "--accel-convention specific-force" in ins.suggested_command
    assert any("only the reflection" in n for n in ins.notes)


def test_reflecting_maps_are_warned():
    from ecompass.normalise import improper_map_warnings

    assert improper_map_warnings("x,y,z", "y,x,-z", False) == []
    w = improper_map_warnings("x,y,z", "-x,y,z", True)
    assert len(w) == 1 and "--mag-axes -x,y,z is a reflection" in w[0] and "gyro" in w[0]
    w = improper_map_warnings("x,-y,z", "x,-y,z", False)
    assert len(w) == 1 and "left-handed" in w[0]


def test_gyro_refuses_a_mirrored_frame_on_the_bag(tmp_path):
    bag = shared(ROS_BAG)
    out = tmp_path / "c.json"
    r = run_cli("calibrate", bag, "--accel-axes", "x,-y,z", "--mag-axes", "x,-y,z", "-o", str(out))
    assert r.returncode == 2 and not out.exists()
    assert "MIRRORED" in r.stderr and "reflections" in r.stderr
    r = run_cli("calibrate", bag, "-o", str(out))
    assert r.returncode == 0 and "handedness (gyro): ok" in r.stdout


# ---------------------------------------------------------------- ranges and scales


def test_raw_int16_counts_with_scales_match_the_physical_copy(tmp_path, broad):
    d, gauss, _, cal_g, _ = broad
    rec = io.read(gauss)
    raw = tmp_path / "raw.csv"
    np.savetxt(raw, np.column_stack([rec.t, np.round(rec.accel * 16384), np.round(rec.mag * 100 * 6.6667)]),
               delimiter=",", header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
    from ecompass.inspect import inspect_file

    ins = inspect_file(str(raw))
    assert "--accel-scale" in ins.suggested_command and "--accel-units g" in ins.suggested_command
    r = run_cli("calibrate", str(raw), "-o", str(tmp_path / "no.json"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and not (tmp_path / "no.json").exists()
    cal = str(tmp_path / "raw.json")
    assert main(["calibrate", str(raw), "--accel-units", "g", "--accel-scale", "16384", "--mag-units", "ut",
                 "--mag-scale", "6.6667", "-o", cal]) == 0
    from ecompass import calfile

    c = calfile.load(cal)
    assert c.conventions.accel_scale == 16384 and c.conventions.mag_scale == pytest.approx(6.6667)
    assert 0.40 < c.field_strength < 0.48
    assert main(["heading", str(raw), "--cal", cal, "-o", str(tmp_path / "h.csv")]) == 0
    assert main(["heading", gauss, "--cal", cal_g, "-o", str(tmp_path / "g.csv")]) == 0
    assert circ_rms(headings(tmp_path / "h.csv"), headings(tmp_path / "g.csv")) < 1.5


@pytest.mark.parametrize("units,expect", [("ut", "gauss"), ("mgauss", "gauss"), ("nt", "gauss")])
def test_wrong_mag_units_at_calibrate_refused_naming_the_units_that_fit(broad, tmp_path, units, expect):
    d, gauss, _, _, _ = broad
    out = tmp_path / "c.json"
    r = run_cli("calibrate", gauss, "--mag-units", units, "-o", str(out))
    assert r.returncode == 2 and not out.exists() and "Traceback" not in r.stderr
    assert f"probably in {expect}" in r.stderr or "no sensor can read" in r.stderr


def test_normalised_field_is_recognised():
    from ecompass.physical import field_range_reason

    why = field_range_reason(1.0, "gauss")
    assert "normalised to unit length" in why and "--mag-scale" in why
    assert field_range_reason(0.45, "gauss") is None
    assert "probably in ut" in field_range_reason(45.0, "gauss")


@pytest.mark.parametrize("value", ["50", "1e308", "0.05", "nan"])
def test_field_option_range_checked(broad, value, tmp_path):
    d, gauss, _, _, _ = broad
    r = run_cli("calibrate", gauss, "--field", value, "-o", str(tmp_path / "c.json"))
    assert r.returncode == 2 and "the Earth's is 0.22-0.67 G" in r.stderr and not (tmp_path / "c.json").exists()


def test_location_records_and_warns_the_field_ratio(broad, tmp_path):
    d, gauss, _, _, _ = broad
    cal = tmp_path / "c.json"
    # Berlin's field (0.50 G) against BROAD's indoor 0.43 G: a 0.87 ratio, past the 1.15 limit.
    r = run_cli("calibrate", gauss, "--location", "52.5,13.4", "--date", "2025-06-01", "-o", str(cal))
    assert r.returncode == 0, r.stderr
    assert "times the World Magnetic Model's" in r.stdout and "warning: field:" in r.stdout
    import json

    q = json.loads(cal.read_text())["quality"]
    assert 0.8 < q["field_ratio_wmm"] < 0.92


# ---------------------------------------------------------------- geometry, mixed units, messages


def _write(path, t, acc, mag):
    np.savetxt(path, np.column_stack([t, acc, mag]), delimiter=",", header="t,ax,ay,az,mx,my,mz",
               comments="", fmt="%.6g")
    return str(path)


def test_field_along_gravity_has_no_heading(tmp_path):
    rng = np.random.default_rng(0)
    n = 300
    acc = np.tile([0, 0, -1.0], (n, 1)) + rng.normal(0, 0.002, (n, 3))
    mag = np.tile([0, 0, 0.5], (n, 1)) + rng.normal(0, 0.002, (n, 3))
    p = _write(tmp_path / "p.csv", np.arange(n) * 0.01, acc, mag)
    r = run_cli("heading", p, "--accel-convention", "specific-force", "-o", "-")
    assert r.returncode == 0 and f"{n} rows, {n} unusable" in r.stderr
    r = run_cli("calibrate", p, "-o", str(tmp_path / "c.json"))
    assert r.returncode == 2 and "0.00 deg" not in r.stdout + r.stderr


def test_x_near_vertical_for_most_rows_is_warned(tmp_path):
    n = 300
    az = np.linspace(0, 2 * np.pi, n)
    acc = np.tile([-1.0, 0, 0], (n, 1))
    mag = np.column_stack([np.full(n, -0.4), 0.2 * np.cos(az), 0.2 * np.sin(az)])
    p = _write(tmp_path / "u.csv", np.arange(n) * 0.01, acc, mag)
    r = run_cli("heading", p, "--accel-convention", "specific-force", "-o", str(tmp_path / "h.csv"))
    assert r.returncode == 0 and "body +x is within 30 deg of the vertical in 300 of 300 rows" in r.stderr


def test_mixed_units_within_a_file_refused(broad, tmp_path):
    d, gauss, _, _, _ = broad
    rec = io.read(gauss)
    mag = rec.mag.copy()
    mag[::2] *= 100.0
    p = _write(tmp_path / "m.csv", rec.t, rec.accel, mag)
    for cmd in (["calibrate", p], ["heading", p]):
        r = run_cli(*cmd, "-o", str(tmp_path / "out"))
        assert r.returncode == 2 and "mixes units" in r.stderr and not (tmp_path / "out").exists()


def test_circular_ranges_never_pass_180():
    from ecompass.inspect import _circular_range, _range_text

    assert _range_text(_circular_range(np.linspace(-10, 20, 100))) == "-10..+20 deg"
    wrap = np.r_[np.linspace(170, 180, 50), np.linspace(-180, -170, 50)]
    assert _range_text(_circular_range(wrap)) == "+170..-170 deg through 180"
    assert "nearly all angles" in _range_text(_circular_range(np.linspace(-236, 110, 500)))
    assert _range_text(_circular_range(np.linspace(-180, 180, 1000))) == "all angles"


def test_note_2d_on_a_sphere_says_it_is_not_planar(broad):
    d, gauss, _, _, _ = broad
    r = run_cli("calibrate", gauss, "--model", "note-2d")
    assert "nan deg" not in r.stdout + r.stderr
    # The note's level-turn method on a whole sphere: flagged, or refused by its dip spread.
    assert "not planar: tilts reach" in r.stdout or (r.returncode == 2 and "dip angle varies" in r.stderr)
