"""The southern hemisphere (issue 8): the accelerometer sign's northern assumption is said, and a
location settles it through the World Magnetic Model."""
import json

import numpy as np
import pytest

from conftest import shared
from ecompass import io
from ecompass.cli import main

BROAD01 = "broad/01_undisturbed_slow_rotation_A"
SYDNEY = "-33.9,151.2"


@pytest.fixture(scope="module")
def south(tmp_path_factory):
    """BROAD 01 (every 8th row) with the field mirrored to point up, as in the southern hemisphere:
    the same motion and the same sensor, the vertical component of the field in the room negated."""
    from scipy.spatial.transform import Rotation

    rows = slice(None, None, 8)
    rec = io.read(shared(BROAD01 + ".csv")).subset(rows)
    truth = np.genfromtxt(shared(BROAD01 + "_truth.csv"), delimiter=",", names=True)[rows]
    q = np.column_stack([truth["qx"], truth["qy"], truth["qz"], truth["qw"]])
    ok = np.all(np.isfinite(q), axis=1)
    r = Rotation.from_quat(q[ok])
    world = r.apply(rec.mag[ok])
    world[:, 2] *= -1.0                                 # ENU: the field now points up
    d = tmp_path_factory.mktemp("south")
    path = d / "south.csv"
    np.savetxt(path, np.column_stack([rec.t[ok], rec.accel[ok], r.inv().apply(world)]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
    still = (np.abs(np.linalg.norm(rec.accel[ok], axis=1) - 1.0) < 0.02) & \
        (np.abs(r.apply([1.0, 0.0, 0.0])[:, 2]) < np.sin(np.radians(40.0)))
    return d, str(path), truth["heading_x_deg"][ok], still


def _rms_after_offset(h, ref, mask):
    e = ((h - ref + 180.0) % 360.0 - 180.0)[mask & np.isfinite(h)]
    off = np.degrees(np.angle(np.mean(np.exp(1j * np.radians(e)))))
    return float(np.sqrt(np.mean(((e - off + 180.0) % 360.0 - 180.0) ** 2)))


def _heading(path, cal, out):
    assert main(["heading", path, "--cal", cal, "--fusion", "off", "-o", str(out)]) == 0
    return np.genfromtxt(out, delimiter=",", names=True)["heading_deg"]


def test_without_a_location_the_northern_assumption_is_a_warning(south, capsys):
    d, path, ref, still = south
    cal = d / "north.json"
    assert main(["calibrate", path, "-o", str(cal)]) == 0
    cap = capsys.readouterr()
    err = cap.out + cap.err          # the quality report (stdout) carries it, as the calibration file does
    warning = next(line for line in err.splitlines() if line.startswith("warning: accel-convention"))
    assert "northern hemisphere" in warning and "--location" in warning
    assert json.loads(cal.read_text())["conventions"]["accel_convention"] == "gravity"
    # ... and rightly so: those headings are mirrored.
    assert _rms_after_offset(_heading(path, str(cal), d / "north.csv"), ref, still) > 30.0


def test_a_southern_location_settles_the_sign_through_the_wmm(south, capsys):
    d, path, ref, still = south
    cal = d / "sydney.json"
    assert main(["calibrate", path, "--location", SYDNEY, "--date", "2026-06-01", "-o", str(cal)]) == 0
    cap = capsys.readouterr()
    err = cap.err + cap.out
    assert "warning: accel-convention" not in err and "expected inclination -6" in err
    c = json.loads(cal.read_text())
    assert c["conventions"]["accel_convention"] == "specific-force" and c["quality"]["dip_deg"] < -60.0
    assert _rms_after_offset(_heading(path, str(cal), d / "sydney.csv"), ref, still) < 6.0


def test_a_given_sign_in_the_south_is_refused_naming_the_assumption(south, capsys):
    _, path, _, _ = south
    assert main(["calibrate", path, "--accel-convention", "specific-force"]) == 2
    err = capsys.readouterr().err
    assert "northern hemisphere is assumed" in err and "--location" in err


def test_the_assumption_travels_with_the_calibration_and_a_southern_site_refuses_it(south, capsys):
    # Before, heading applied a sign detected under the northern assumption without a word, and with
    # --location in the south it wrote mirrored headings with exit 0.
    d, path, _, _ = south
    cal = d / "north2.json"
    assert main(["calibrate", path, "-o", str(cal)]) == 0
    cap = capsys.readouterr()
    said = (cap.out + cap.err).splitlines()
    assert sum("was chosen only because the field is assumed to point down" in line for line in said) == 1
    assert [r["code"] for r in json.loads(cal.read_text())["quality"]["reasons"]].count("hemisphere") == 1
    out = d / "h_north.csv"
    assert main(["heading", path, "--cal", str(cal), "--fusion", "off", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert any(line.startswith(f"warning: {cal}: accel-convention: gravity") for line in err.splitlines())
    out2 = d / "h_sydney.csv"
    assert main(["heading", path, "--cal", str(cal), "--location", SYDNEY, "--date", "2026-06-01",
                 "-o", str(out2)]) == 2
    err = capsys.readouterr().err
    line = [x for x in err.splitlines() if "error" in x]
    assert len(line) == 1 and path in line[0] and "mirrored" in line[0] and "--location" in line[0]
    assert "Traceback" not in err and not out2.exists()
    # A northern site agrees with the sign: no refusal, and the assumption is then settled.
    out3 = d / "h_delft.csv"
    assert main(["heading", path, "--cal", str(cal), "--location", "52.0,4.4", "--date", "2026-06-01",
                 "-o", str(out3)]) == 0
    assert "assumed to point down" not in capsys.readouterr().err
