"""``heading`` without a calibration refuses a file whose magnetometer axes are not the accelerometer's.

Before, nothing compared the two sensors' axes when no calibration was applied: a logger that wrote
the magnetometer's columns turned or swapped gave a wrong heading on every row, with exit 0.
"""
from importlib import resources

import numpy as np
import pytest

from ecompass.cli import main

COLUMNS = ["t", "ax", "ay", "az", "mx", "my", "mz", "gx", "gy", "gz"]


def _demo():
    path = resources.files("ecompass").joinpath("data/broad_01_demo.csv")
    lines = path.read_text().splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("t,"))
    return np.genfromtxt(str(path), delimiter=",", skip_header=head, names=True)


def _write(path, d, mag, gyro=False):
    cols = [d["t"], d["ax"], d["ay"], d["az"], *mag] + ([d["gx"], d["gy"], d["gz"]] if gyro else [])
    names = COLUMNS[:7] + (COLUMNS[7:] if gyro else [])
    np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(names), comments="", fmt="%.6f")
    return str(path)


def _heading(path, out, *flags):
    assert main(["heading", path, "-o", str(out), *flags]) == 0
    return np.genfromtxt(out, delimiter=",", names=True)["heading_deg"]


def _refusal(path, out, capsys, *flags):
    assert main(["heading", path, "-o", str(out), *flags]) == 2
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "error" in x]
    assert len(lines) == 1 and path in lines[0] and "Traceback" not in err
    assert not out.exists()
    return lines[0]


@pytest.fixture(scope="module")
def demo():
    return _demo()


def test_turned_magnetometer_columns_are_refused_and_the_advice_is_right(demo, tmp_path, capsys):
    d = demo
    right = _heading(_write(tmp_path / "right.csv", d, [d["mx"], d["my"], d["mz"]]), tmp_path / "h0.csv")
    # The logger wrote the magnetometer turned by 90 deg about z: file x = body y, file y = -body x.
    turned = _write(tmp_path / "turned.csv", d, [d["my"], -d["mx"], d["mz"]])
    line = _refusal(turned, tmp_path / "h1.csv", capsys)
    assert "--mag-axes -y,x,z --accel-convention specific-force" in line
    fixed = _heading(turned, tmp_path / "h2.csv", "--mag-axes", "-y,x,z", "--accel-convention", "specific-force")
    assert np.nanmax(np.abs((fixed - right + 180) % 360 - 180)) < 1e-3


def test_swapped_columns_name_both_readings_and_the_mirrored_one_is_right(demo, tmp_path, capsys):
    d = demo
    right = _heading(_write(tmp_path / "right.csv", d, [d["mx"], d["my"], d["mz"]]), tmp_path / "h0.csv")
    swapped = _write(tmp_path / "swapped.csv", d, [d["my"], d["mx"], d["mz"]])
    line = _refusal(swapped, tmp_path / "h1.csv", capsys)
    # A swap is a mirror image; negating both sensors fits as well, so both are named, neither chosen.
    assert "--mag-axes -y,-x,-z --accel-convention gravity" in line
    assert "--mag-axes y,x,z --accel-convention specific-force" in line and "cannot tell them apart" in line
    fixed = _heading(swapped, tmp_path / "h2.csv", "--mag-axes", "y,x,z", "--accel-convention", "specific-force")
    assert np.nanmax(np.abs((fixed - right + 180) % 360 - 180)) < 1e-3


def test_the_fused_path_checks_too(demo, tmp_path, capsys):
    d = demo
    turned = _write(tmp_path / "turned_gyro.csv", d, [d["my"], -d["mx"], d["mz"]], gyro=True)
    line = _refusal(turned, tmp_path / "h.csv", capsys)
    assert "--mag-axes -y,x,z" in line


def test_right_axes_and_given_axes_are_left_alone(demo, tmp_path):
    d = demo
    right = _write(tmp_path / "right.csv", d, [d["mx"], d["my"], d["mz"]])
    assert main(["heading", right, "-o", str(tmp_path / "a.csv")]) == 0
    # What the user gives is used as given (they may know better than the search).
    turned = _write(tmp_path / "turned.csv", d, [d["my"], -d["mx"], d["mz"]])
    assert main(["heading", turned, "--mag-axes", "x,y,z", "-o", str(tmp_path / "b.csv")]) == 0
