"""End-to-end: `ecompass heading` and `ecompass demo` on real recordings."""
import subprocess
import sys

import numpy as np
import pytest

from conftest import shared
from ecompass.cli import main
from ecompass.evaluate import heading_error, quasi_static, x_axis_elevation_deg

BROAD01 = "broad/01_undisturbed_slow_rotation_A"


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "ecompass", *args], capture_output=True, text=True)


def read_out(path):
    return np.genfromtxt(path, delimiter=",", names=True)


def test_heading_on_broad_matches_optical_reference(tmp_path):
    data = shared(BROAD01 + ".csv")
    cal = tmp_path / "cal.json"
    out = tmp_path / "h.csv"
    assert main(["calibrate", data, "--accel-convention", "specific-force", "-o", str(cal)]) == 0
    assert main(["heading", data, "--cal", str(cal), "-o", str(out)]) == 0
    h = read_out(out)
    truth = np.genfromtxt(shared(BROAD01 + "_truth.csv"), delimiter=",", names=True)
    imu = np.genfromtxt(data, delimiter=",", names=True)
    gyr = np.genfromtxt(shared(BROAD01 + "_gyr.csv"), delimiter=",", names=True)
    assert len(h) == len(imu)                                     # one row per input row, in order
    assert np.allclose(h["t"], imu["t"] - imu["t"][0])
    down = -np.column_stack([imu["ax"], imu["ay"], imu["az"]])
    gyro = np.column_stack([gyr["gx"], gyr["gy"], gyr["gz"]])
    quat = np.column_stack([truth["qw"], truth["qx"], truth["qy"], truth["qz"]])
    mask = quasi_static(down, gyro) & (np.abs(x_axis_elevation_deg(quat)) < 40)
    err = heading_error(h["heading_deg"], truth["heading_x_deg"], mask)
    assert err.n > 10000
    assert err.rms < 3.6 and abs(err.offset) < 3.0, err.line()
    # The gate keeps several headings, so the mirrored (wrong-sign) heading is far off.
    wrong = heading_error(360.0 - h["heading_deg"], truth["heading_x_deg"], mask)
    assert wrong.rms > 10


def test_heading_without_cal_to_stdout_and_nan_rows(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("t,ax,ay,az,mx,my,mz\n0,0,0,-1,0.2,0,0.4\n0.1,0,0,-1,nan,0,0.4\n0.2,0,0,-1,0,0,0\n"
                 "0.3,0,0,-1,0,-0.2,0.4\n")
    r = run_cli("heading", str(p), "--accel-convention", "specific-force", "--mag-units", "gauss", "-o", "-")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.strip().splitlines()
    assert lines[0] == "t,roll_deg,pitch_deg,heading_deg,qw,qx,qy,qz,mag_disturbed"
    vals = [ln.split(",")[3] for ln in lines[1:]]
    assert float(vals[0]) == pytest.approx(0.0) and vals[1] == "nan" and vals[2] == "nan"
    assert float(vals[3]) == pytest.approx(90.0)
    assert "2 unusable" in r.stderr


@pytest.mark.parametrize("args,match", [
    (["heading", "/no/such.csv"], "no such file"),
    (["heading", "{csv}", "--cal", "/no/cal.json"], "calibration file not found"),
    (["heading", "{csv}", "--mag-axes", "x,x,z"], "--mag-axes"),
    (["calibrate", "{bad}"], "line 3"),
])
def test_user_errors_are_one_line_without_traceback(tmp_path, args, match):
    good = tmp_path / "g.csv"
    good.write_text("ax,ay,az,mx,my,mz\n0,0,1,0.2,0,0.4\n")
    bad = tmp_path / "b.csv"
    bad.write_text("ax,ay,az,mx,my,mz\n0,0,1,0.2,0,0.4\n0,0,1,0.2,zz,0.4\n")
    args = [a.format(csv=good, bad=bad) for a in args]
    r = run_cli(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and match in r.stderr


def test_heading_refuses_to_overwrite_its_input(tmp_path):
    p = tmp_path / "d.csv"
    text = "ax,ay,az,mx,my,mz\n0,0,1,0.2,0,0.4\n"
    p.write_text(text)
    r = run_cli("heading", str(p), "-o", str(p))
    assert r.returncode == 2 and "refusing to overwrite" in r.stderr
    assert p.read_text() == text


def test_demo_runs_and_scores(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "calibrated:" in out and "quasi-static" in out
    assert (tmp_path / "calibration.json").exists() and (tmp_path / "heading.csv").exists()
    from ecompass.demo import run_demo

    res = run_demo()
    assert res.quasi_static > 500
    # 3.56 deg with `diagonal` (the `full` step wins in only about half the bootstrap resamples, so the
    # margin keeps the simpler model, and the report adds their 2.9 deg difference to the expected error).
    assert res.error_cal.rms < 3.6 and res.error_cal.rms <= res.error_raw.rms
    assert res.run.calibration.quality["expected_heading_error_deg"]["level"] > 1.0


@pytest.mark.parametrize("extra, said", [
    (["--filter-mode", "online", "--gyro-offset", "0.1"],
     "--filter-mode online, --gyro-offset 0.1: these apply to the fused heading only, and there is no gyro to fuse"),
    (["--fusion", "off", "--gyro", "GYR", "--apply-cal", "always"],
     "--gyro GYR, --apply-cal always: these apply to the fused heading only, and --fusion off is given"),
    ([], None),
])
def test_fusion_options_on_a_per_sample_heading_are_said_unused(tmp_path, capsys, extra, said):
    """BROAD 01 without its gyro: options only the fused heading reads change nothing, and the note says so;
    the rows are the per-sample heading's, the same as without the options."""
    data, gyr = shared(BROAD01 + ".csv"), shared(BROAD01 + "_gyr.csv")
    plain, out = tmp_path / "plain.csv", tmp_path / "out.csv"
    assert main(["heading", data, "-o", str(plain)]) == 0
    capsys.readouterr()
    assert main(["heading", data, "-o", str(out), *[gyr if a == "GYR" else a for a in extra]]) == 0
    err = capsys.readouterr().err.replace(gyr, "GYR")
    if said is None:
        assert "fused heading only" not in err
    else:
        assert said in err and "the heading is per sample" in err, err
    assert out.read_bytes() == plain.read_bytes()
