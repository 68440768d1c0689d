"""`ecompass heading` says when the units given and the data disagree: an accelerometer that cannot read
gravity is refused, a raw field far from any Earth's in the units given is a warning (its direction, and so the
heading, does not depend on them), and the normalisation's own warnings reach the fused path too."""
from importlib import resources

import numpy as np
import pytest

from ecompass import physical
from ecompass.cli import main
from ecompass.errors import UserError

DEMO = str(resources.files("ecompass").joinpath("data/broad_01_demo.csv"))


def _lines(capsys):
    cap = capsys.readouterr()
    return (cap.out + cap.err).splitlines()


@pytest.fixture(scope="module")
def cal(tmp_path_factory):
    path = tmp_path_factory.mktemp("units") / "cal.json"
    assert main(["calibrate", DEMO, "-o", str(path)]) == 0
    return str(path)


@pytest.mark.parametrize("extra", [[], ["--fusion", "off"], ["with-cal"], ["with-cal", "--fusion", "off"]])
def test_accelerometer_read_in_the_wrong_units_is_refused(tmp_path, capsys, cal, extra):
    args = [a for a in extra if a != "with-cal"] + (["--cal", cal] if "with-cal" in extra else [])
    out = tmp_path / "h.csv"
    capsys.readouterr()
    assert main(["heading", DEMO, "--accel-units", "m/s2", "-o", str(out), *args]) == 2
    err = [ln for ln in _lines(capsys) if "error:" in ln]
    assert len(err) == 1
    assert DEMO in err[0] and "0.1028 g" in err[0] and "--accel-units g)" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("extra", [[], ["--fusion", "off"]])
def test_a_field_far_from_the_earths_in_the_units_given_is_said(tmp_path, capsys, extra):
    plain, given = tmp_path / "plain.csv", tmp_path / "nt.csv"
    assert main(["heading", DEMO, "-o", str(plain), *extra]) == 0
    assert not [ln for ln in _lines(capsys) if ln.startswith("warning:")]
    assert main(["heading", DEMO, "--mag-units", "nt", "-o", str(given), *extra]) == 0
    warn = [ln for ln in _lines(capsys) if ln.startswith("warning:")]
    assert len(warn) == 1
    assert DEMO in warn[0] and "4.327e-06 G" in warn[0] and "--mag-units gauss" in warn[0]
    # The direction of the field is the same in any units: so is every heading.
    a = np.genfromtxt(plain, delimiter=",", names=True)
    b = np.genfromtxt(given, delimiter=",", names=True)
    assert np.array_equal(a["heading_deg"], b["heading_deg"], equal_nan=True)


def test_the_fused_heading_repeats_the_hemisphere_assumption(tmp_path, capsys):
    # The demo with its accelerometer negated reads as the gravity sign only under the northern assumption.
    d = np.genfromtxt(DEMO, delimiter=",", names=True)
    a = np.array(d.tolist())
    a[:, 1:4] *= -1.0
    path = tmp_path / "gravity.csv"
    np.savetxt(path, a, delimiter=",", header=",".join(d.dtype.names), comments="", fmt="%.6f")
    assert main(["heading", str(path), "-o", str(tmp_path / "h.csv")]) == 0
    lines = _lines(capsys)
    assert any(ln.startswith("note: heading: fused with VQF") for ln in lines)
    assert any(ln.startswith("warning: accel-convention: gravity") and "--location" in ln for ln in lines)


def test_units_check_known_answers():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(200, 3))
    unit = v / np.linalg.norm(v, axis=1)[:, None]
    down, mag = unit * 1.0, unit * 0.45
    assert physical.recorded_units_check(down, mag, "g", 1.0, "gauss", "f.csv", False) == []
    # Hard iron widens the raw field: 1.8 G raw is still taken as gauss, 2.5 G is not.
    assert physical.recorded_units_check(down, unit * 1.8, "g", 1.0, "gauss", "f.csv", False) == []
    w = physical.recorded_units_check(down, unit * 45.0, "g", 1.0, "gauss", "f.csv", False)
    assert len(w) == 1 and w[0].startswith("f.csv: the field strength is 45 G") and "--mag-units ut" in w[0]
    # With a calibration the field is checked after applying it, not here.
    assert physical.recorded_units_check(down, unit * 45.0, "g", 1.0, "gauss", "f.csv", True) == []
    with pytest.raises(UserError, match=r"f.csv: the accelerometer reads 9.81 g .*--accel-units m/s2\)"):
        physical.recorded_units_check(unit * 9.81, mag, "g", 1.0, "gauss", "f.csv", False)
    with pytest.raises(UserError, match=r"raw integer readings give --accel-units g --accel-scale 4096"):
        physical.recorded_units_check(unit * 4096.0, mag, "g", 1.0, "gauss", "f.csv", True)
    # Too few rows to judge: nothing is said.
    assert physical.recorded_units_check(unit[:5] * 9.81, mag[:5] * 100, "g", 1.0, "gauss", "f.csv", False) == []


def test_swapped_sensor_columns_are_named(tmp_path, capsys):
    d = np.genfromtxt(DEMO, delimiter=",", names=True)
    a = np.array(d.tolist())
    a[:, 1:4], a[:, 4:7] = a[:, 4:7].copy(), a[:, 1:4].copy()
    path = tmp_path / "swapped.csv"
    np.savetxt(path, a, delimiter=",", header=",".join(d.dtype.names), comments="", fmt="%.6f")
    assert main(["heading", str(path), "-o", str(tmp_path / "h.csv")]) == 2
    err = [ln for ln in _lines(capsys) if "error:" in ln]
    assert len(err) == 1 and "the accelerometer reads 0.4327 g" in err[0]
    assert "the magnetometer columns read 1.008 (median magnitude)" in err[0] and "swapped?" in err[0]
