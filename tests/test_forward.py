"""``--forward AXIS``: the heading of another board axis, recorded in the calibration and turned exactly."""
import json

import numpy as np
import pytest

from conftest import shared
from ecompass import io
from ecompass.cli import main
from ecompass.conventions import FORWARD_MAPS, forward_map, parse_axes
from ecompass.errors import UserError

BROAD01 = "broad/01_undisturbed_slow_rotation_A"


def test_every_forward_map_is_a_proper_rotation_that_makes_the_axis_body_x():
    for axis, spec in FORWARD_MAPS.items():
        f = forward_map(axis)
        assert np.linalg.det(f) == pytest.approx(1.0)
        board = np.zeros(3)
        board["xyz".index(axis[-1])] = -1.0 if axis.startswith("-") else 1.0
        assert np.allclose(f @ board, [1.0, 0.0, 0.0])
        assert np.array_equal(f, parse_axes(spec))
    with pytest.raises(UserError, match="--forward"):
        forward_map("w")


@pytest.fixture(scope="module")
def broad(tmp_path_factory):
    d = tmp_path_factory.mktemp("fwd")
    rows = slice(None, None, 8)
    rec = io.read(shared(BROAD01 + ".csv")).subset(rows)
    path = d / "b.csv"
    np.savetxt(path, np.column_stack([rec.t, rec.accel, rec.mag]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
    truth = np.genfromtxt(shared(BROAD01 + "_truth.csv"), delimiter=",", names=True)[rows]
    return d, str(path), truth


def _heading(args, out):
    assert main(["heading", *args, "--fusion", "off", "-o", str(out)]) == 0
    return np.genfromtxt(out, delimiter=",", names=True)["heading_deg"]


def _wrap(a):
    return (a + 180.0) % 360.0 - 180.0


@pytest.mark.parametrize("axis", ["z", "-y", "-x"])
def test_known_answer_heading_of_a_board_mounted_another_way(tmp_path, axis, capsys):
    """A board whose ``axis`` points forward, turning level: ``--forward axis`` gives the vehicle's heading."""
    from ecompass.fit import simulate as sim

    rng = np.random.default_rng(5)
    rot = sim.attitudes_level(2000, rng, max_tilt_deg=10.0)            # the vehicle (x forward), to NED
    truth = sim.Truth(np.zeros(3), np.eye(3), np.eye(3), 0.5, 60.0)
    down, mag, _ = sim.samples(rot, truth, rng, mag_noise=0.0005, accel_noise=0.001)
    f = forward_map(axis)                       # vehicle = F board, so board = F^T vehicle
    acc_board, mag_board = -(down @ f), mag @ f  # rows: (F^T v)^T = v^T F; specific force is -down
    path = tmp_path / "upright.csv"
    np.savetxt(path, np.column_stack([np.arange(2000) * 0.02, acc_board, mag_board]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
    h = _heading([str(path), "--forward", axis, "--accel-convention", "specific-force"], tmp_path / "h.csv")
    assert f"board's {axis} axis" in capsys.readouterr().err
    e = _wrap(h - sim.true_heading_deg(rot))
    assert np.sqrt(np.mean(e ** 2)) < 0.3


def test_forward_z_gives_the_heading_of_the_boards_z_axis(broad, capsys):
    from scipy.spatial.transform import Rotation

    d, path, truth = broad
    cal = d / "z.json"
    assert main(["calibrate", path, "--forward", "z", "-o", str(cal)]) == 0
    out = capsys.readouterr().out
    assert "forward: z" in out                       # the report's conventions line
    conv = json.loads(cal.read_text())["conventions"]
    assert conv["forward"] == "z" and conv["accel_axes"] == "z,y,-x" and conv["mag_axes"] == "z,y,-x"
    h = _heading([path, "--cal", str(cal)], d / "z.csv")          # the calibration's forward axis is kept
    err = capsys.readouterr().err
    assert "board's z axis" in err
    # The optical reference (sensor to ENU): heading of the board's z axis, clockwise from north.
    q = np.column_stack([truth["qx"], truth["qy"], truth["qz"], truth["qw"]])
    ok = np.all(np.isfinite(q), axis=1)
    v = np.full((len(q), 3), np.nan)
    v[ok] = Rotation.from_quat(q[ok]).apply([0.0, 0.0, 1.0])
    ref = np.degrees(np.arctan2(v[:, 0], v[:, 1])) % 360.0
    level = np.abs(v[:, 2]) < np.sin(np.radians(40.0))
    e = _wrap(h - ref)[level & np.isfinite(h)]
    e = _wrap(e - np.degrees(np.angle(np.mean(np.exp(1j * np.radians(e))))))
    # About 10 deg: BROAD 01 holds its z axis level mostly while moving (the +x heading of the same
    # samples is off by 5.5 deg); a wrong map would be tens of degrees off.
    assert len(e) > 500 and np.sqrt(np.mean(e ** 2)) < 13.0
    # ... and not that of +x (the default), which differs by far more.
    hx = _heading([path], d / "x_raw.csv")
    assert np.sqrt(np.nanmean(_wrap(hx - h)[level] ** 2)) > 30.0


def test_a_calibration_of_x_is_turned_exactly_to_forward_z(broad, capsys):
    d, path, _ = broad
    cal_x, cal_z = d / "x.json", d / "z2.json"
    assert main(["calibrate", path, "-o", str(cal_x)]) == 0
    assert main(["calibrate", path, "--forward", "z", "-o", str(cal_z)]) == 0
    capsys.readouterr()
    turned = _heading([path, "--cal", str(cal_x), "--forward", "z"], d / "turned.csv")
    err = capsys.readouterr().err
    assert "turned exactly" in err and "(--forward x -> z)" in err
    direct = _heading([path, "--cal", str(cal_z)], d / "direct.csv")
    assert np.sqrt(np.nanmean(_wrap(turned - direct) ** 2)) < 1.0
    # A forward-z calibration applied with --forward x turns back the same way.
    back = _heading([path, "--cal", str(cal_z), "--forward", "x"], d / "back.csv")
    own = _heading([path, "--cal", str(cal_x)], d / "own.csv")
    assert np.sqrt(np.nanmean(_wrap(back - own) ** 2)) < 1.0


def test_a_bad_forward_in_a_calibration_file_is_one_line(tmp_path, capsys):
    from ecompass import calfile

    p = tmp_path / "c.json"
    from ecompass.conventions import Conventions

    d = json.loads(calfile.dumps(calfile.Calibration(offset=np.zeros(3), matrix=np.eye(3), model="offset",
                                                     conventions=Conventions(), field_strength=0.5,
                                                     residual_pct=1.0, samples=100)))
    d["conventions"]["forward"] = "q"
    p.write_text(json.dumps(d))
    with pytest.raises(UserError, match="conventions.forward"):
        calfile.load(str(p))


def test_inspect_reports_and_suggests_forward(broad, capsys):
    # Before, inspect took --forward and dropped it: the suggested command lost it, and roll and pitch were
    # those of board x. The same data turned by hand into body axes must give the same frame and tilt.
    d, path, _ = broad
    assert main(["inspect", path, "--forward", "z", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["forward"] == "z"
    assert got["suggested_command"].split()[-3:-2] == ["z"] and "--forward z" in got["suggested_command"]
    rec = io.read(path)
    f = forward_map("z")
    turned = d / "turned.csv"
    np.savetxt(turned, np.column_stack([rec.t, rec.accel @ f.T, rec.mag @ f.T]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
    assert main(["inspect", str(turned), "--json"]) == 0
    ref = json.loads(capsys.readouterr().out)
    assert ref["forward"] == "x" and "--forward" not in ref["suggested_command"]
    assert got["frame"] == ref["frame"]
    for k in ("roll_deg", "pitch_deg"):
        assert np.allclose(got["tilt"][k], ref["tilt"][k], atol=1e-6)
    # Plain inspect of the board file reports board x's tilt, which differs.
    assert main(["inspect", path, "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert not np.allclose(plain["tilt"]["pitch_deg"], got["tilt"]["pitch_deg"], atol=1.0)
    assert main(["inspect", path, "--forward", "z"]) == 0
    assert "forward: the board's z axis (--forward z)" in capsys.readouterr().out
