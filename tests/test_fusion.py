"""Fused orientation: still data, a synthetic rotation with a gyro bias, BROAD end to end."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("vqf")

from conftest import shared  # noqa: E402
from ecompass import fuse, heading_run, pipeline  # noqa: E402
from ecompass import quaternion as quat  # noqa: E402
from ecompass.evaluate import wrap180  # noqa: E402
from ecompass.orientation_error import orientation_error  # noqa: E402
from synth import earth_field, true_heading_deg  # noqa: E402


def test_still_data_fused_heading_equals_per_sample():
    rng = np.random.default_rng(3)
    n, ts = 3000, 0.01
    rot = Rotation.from_euler("ZYX", [37.0, 8.0, -12.0], degrees=True)
    down = np.tile(rot.inv().apply([0, 0, 1.0]), (n, 1)) + rng.normal(0, 1e-3, (n, 3))
    mag = np.tile(rot.inv().apply(earth_field(0.5, 60.0)), (n, 1)) + rng.normal(0, 5e-4, (n, 3))
    gyro = rng.normal(0, 1e-3, (n, 3))
    res = fuse(np.arange(n) * ts, down, mag, gyro, earth="ned")
    settled = slice(n // 2, None)
    d = wrap180(res.heading_deg[settled] - res.static_heading_deg[settled])
    assert np.abs(np.mean(d)) < 0.2 and np.max(np.abs(d)) < 1.0
    assert abs(wrap180(np.median(res.heading_deg[settled]) - 37.0)) < 0.3
    assert not res.own_disturbed.any()


def test_synthetic_rotation_with_gyro_bias_is_recovered():
    ts, n = 0.01, 12000
    t = np.arange(n) * ts
    w = np.column_stack([0.6 * np.sin(0.31 * t), 0.5 * np.sin(0.23 * t + 1), 0.8 * np.sin(0.17 * t + 2)])
    w[:1000] = 0.0                      # 10 s at rest first, as a real log starts
    rots = [Rotation.identity()]
    for k in range(n - 1):
        rots.append(rots[-1] * Rotation.from_rotvec(w[k] * ts))
    rot = Rotation.concatenate(rots)
    bias = np.array([0.02, -0.015, 0.01])
    down = rot.inv().apply([0, 0, 1.0])
    mag = rot.inv().apply(earth_field(0.5, 60.0))
    res = fuse(t, down, mag, w + bias, earth="ned")
    truth = true_heading_deg(rot)
    late = slice(n // 2, None)
    err = wrap180(res.heading_deg[late] - truth[late])
    assert np.sqrt(np.mean(err ** 2)) < 0.5
    np.testing.assert_allclose(res.gyro_bias[-1], bias, atol=3e-3)
    q_true = quat.normalise(rot.as_quat(scalar_first=True))
    e = orientation_error(res.q[late], q_true[late])
    assert e.total_rms_deg < 0.5
    # The same in ENU: heading is unchanged, the quaternion differs by the frame swap.
    enu = fuse(t, down, mag, w + bias, earth="enu")
    assert np.nanmax(np.abs(wrap180(enu.heading_deg - res.heading_deg))) < 1e-6
    np.testing.assert_allclose(np.abs(quat.enu_to_ned(enu.q)), np.abs(res.q), atol=1e-9)


def _broad(name):
    base = shared(f"broad/{name}.csv")[:-4]
    truth = np.loadtxt(base + "_truth.csv", delimiter=",", skiprows=1)
    return base, truth[:, 4:8], truth[:, 9] > 0


def test_broad_01_cli_fused_beats_per_sample(tmp_path):
    import subprocess
    import sys

    base, ref, mv = _broad("01_undisturbed_slow_rotation_A")
    out = tmp_path / "h.csv"
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", base + ".csv", "--gyro", base + "_gyr.csv",
                        "--earth", "enu", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "fused with VQF" in r.stderr and "gyro-units: detected rad/s" in r.stderr
    h = np.genfromtxt(out, delimiter=",", names=True)
    q = np.column_stack([h["qw"], h["qx"], h["qy"], h["qz"]])
    fused = orientation_error(q, ref, mv)
    static = orientation_error(quat.from_triad(*_static_inputs(base + ".csv"), "enu"), ref, mv)
    assert fused.samples > 10000
    assert fused.heading_rms_deg < 6.0 < static.heading_rms_deg
    # Seen but not used: a sidecar beside the file without --gyro.
    r2 = subprocess.run([sys.executable, "-m", "ecompass", "heading", base + ".csv", "-o", str(tmp_path / "s.csv")],
                        capture_output=True, text=True)
    assert r2.returncode == 0 and "seen but not used" in r2.stderr and "not quasi-static" in r2.stderr


def _static_inputs(path):
    norm, _ = pipeline.load_normalised(path)
    return norm.down, norm.mag


def test_gyro_table_with_other_rows_is_one_line_error(tmp_path):
    import subprocess
    import sys

    base, _, _ = _broad("01_undisturbed_slow_rotation_A")
    g = tmp_path / "g.csv"
    g.write_text("t,gx,gy,gz\n0,0,0,0\n0.0035,0,0,0\n")
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", base + ".csv", "--gyro", str(g)],
                       capture_output=True, text=True)
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert last.startswith("ecompass: --gyro") or last.startswith("--gyro") or "--gyro" in last
    assert "2 rows" in last and "56940" in last


def test_units_axes_and_offset_detection_on_broad():
    from ecompass.gyro_conventions import resolve_gyro, shift
    from ecompass.errors import UserError

    base, _, _ = _broad("01_undisturbed_slow_rotation_A")
    norm, _ = pipeline.load_normalised(base + ".csv")
    g = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)[:, 1:]
    _, info = resolve_gyro(norm.t, norm.down, norm.mag, np.degrees(g))
    assert info.units == "deg/s"
    _, info = resolve_gyro(norm.t, norm.down, norm.mag, g)
    assert info.units == "rad/s" and info.axes_found == "x,y,z" and not info.offset_applied
    lagged = shift(norm.t, g, -0.06)     # the gyro 60 ms late
    g2, info = resolve_gyro(norm.t, norm.down, norm.mag, lagged)
    assert info.offset_applied and info.offset_s == pytest.approx(0.06, abs=0.01)
    with pytest.raises(UserError, match="--gyro-axes y,x,-z"):
        resolve_gyro(norm.t, norm.down, norm.mag, g[:, [1, 0, 2]] * [1, 1, -1], axes_map="x,y,z")



def test_given_gyro_units_that_disagree_with_the_data_are_refused():
    from ecompass.gyro_conventions import resolve_gyro
    from ecompass.errors import UserError

    base, _, _ = _broad("01_undisturbed_slow_rotation_A")
    norm, _ = pipeline.load_normalised(base + ".csv")
    g = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)[:, 1:]     # rad/s
    with pytest.raises(UserError, match="--gyro-units deg/s disagrees.*give --gyro-units rad/s"):
        resolve_gyro(norm.t, norm.down, norm.mag, g, units="deg/s")
    with pytest.raises(UserError, match="--gyro-units rad/s disagrees.*give --gyro-units deg/s"):
        resolve_gyro(norm.t, norm.down, norm.mag, np.degrees(g), units="rad/s")
    _, info = resolve_gyro(norm.t, norm.down, norm.mag, g, units="rad/s")
    assert info.units == "rad/s"


def test_a_gyro_that_does_not_measure_the_motion_is_refused(tmp_path, capsys):
    # Before, a gyro of zeros was "assumed rad/s (the data turn too little)" and one of noise "detected
    # rad/s ... check the gyro scale", and both were fused with exit 0 (every sample flagged disturbed).
    from ecompass.cli import main
    from ecompass.gyro_conventions import resolve_gyro
    from ecompass.errors import UserError

    base, _, _ = _broad("01_undisturbed_slow_rotation_A")
    norm, _ = pipeline.load_normalised(base + ".csv")
    g = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)[:, 1:]     # rad/s
    with pytest.raises(UserError, match="^b.csv: the gyro reads zero while the accelerometer and magnetometer turn"):
        resolve_gyro(norm.t, norm.down, norm.mag, np.zeros_like(g), source="b.csv")
    noise = np.random.default_rng(0).normal(0.0, 0.5, g.shape)
    with pytest.raises(UserError, match="fits neither rad/s nor deg/s"):
        resolve_gyro(norm.t, norm.down, norm.mag, noise)
    # Raw counts (16.4 LSB per deg/s) are 940x rad/s: no unit either.
    with pytest.raises(UserError, match="fits neither rad/s nor deg/s"):
        resolve_gyro(norm.t, norm.down, norm.mag, np.degrees(g) * 16.4)
    # End to end: one line naming the file, nothing written; --fusion off still gives the per-sample heading.
    rows = slice(None, None, 16)
    data = np.loadtxt(base + ".csv", delimiter=",", skiprows=1)[rows]
    src = tmp_path / "zero_gyro.csv"
    np.savetxt(src, np.column_stack([data[:, :7], np.zeros((len(data), 3))]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz,gx,gy,gz", comments="", fmt="%.7g")
    out = tmp_path / "h.csv"
    assert main(["heading", str(src), "-o", str(out)]) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if "error" in x]
    assert len(err) == 1 and str(src) in err[0] and "--fusion off" in err[0] and not out.exists()
    assert main(["heading", str(src), "--fusion", "off", "-o", str(out)]) == 0

def test_no_gyro_says_share_not_quasi_static():
    rng = np.random.default_rng(0)
    from ecompass.normalise import normalise
    from ecompass.recording import Recording

    n = 500
    acc = np.tile([0, 0, 1.0], (n, 1))
    acc[:100] *= 1.3                     # 20 % accelerating
    rec = Recording(np.arange(n) * 0.01, acc, np.tile([0.2, 0, -0.4], (n, 1)) + rng.normal(0, 1e-4, (n, 3)))
    norm = normalise(rec, accel_convention="specific-force", mag_units="gauss", accel_units="g")
    run = heading_run.run_heading(norm, rec)
    assert run.method == "per-sample"
    assert any("20.0 % of samples are not quasi-static" in m and "record the gyro" in m for m in run.messages)


def test_auto_without_the_vqf_package_falls_back_to_per_sample(monkeypatch):
    from ecompass.normalise import normalise
    from ecompass.recording import Recording

    monkeypatch.setattr(heading_run, "fusion_available", lambda: False)
    n = 400
    rng = np.random.default_rng(1)
    rec = Recording(np.arange(n) * 0.01, np.tile([0, 0, 1.0], (n, 1)),
                    np.tile([0.2, 0, -0.4], (n, 1)) + rng.normal(0, 1e-4, (n, 3)), rng.normal(0, 1e-3, (n, 3)))
    norm = normalise(rec, accel_convention="specific-force", mag_units="gauss", accel_units="g")
    run = heading_run.run_heading(norm, rec, fusion="auto")
    assert run.method == "per-sample" and np.isfinite(run.heading_deg).all()
    assert any("vqf package is not installed" in m and "ecompass[fusion]" in m for m in run.messages)
    assert not any("record the gyro" in m for m in run.messages)


def test_disturbance_note_names_where_the_inclination_came_from(tmp_path):
    from ecompass import calfile

    base = shared("broad/32_disturbed_attached_magnet_1cm.csv")[:-4]
    norm, _ = pipeline.load_for_calibration(base + ".csv")
    calfile.save(pipeline.calibrate(norm).calibration, str(tmp_path / "c.json"))
    cal = calfile.load(str(tmp_path / "c.json"))
    run, _, lines = heading_run.heading_of_file(base + ".csv", cal, "c.json", base + "_gyr.csv")
    (note,) = [ln for ln in lines if "magnetometer flagged disturbed" in ln]
    assert "deg (calibration)" in note and "(given)" not in note
    run, _, lines = heading_run.heading_of_file(base + ".csv", cal, "c.json", base + "_gyr.csv",
                                                inclination_deg=68.0)
    (note,) = [ln for ln in lines if "magnetometer flagged disturbed" in ln]
    assert "68.0 deg (World Magnetic Model at --location)" in note


def test_heading_report_on_the_fused_path_draws_the_fused_heading(tmp_path):
    import subprocess
    import sys

    base, _, _ = _broad("01_undisturbed_slow_rotation_A")
    html = tmp_path / "h.html"
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", base + ".csv", "--gyro", base + "_gyr.csv",
                        "-o", str(tmp_path / "h.csv"), "--report", str(html)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    text = html.read_text()
    assert "heading (vqf-offline)" in text and "per-sample (accelerometer + magnetometer)" in text
    assert "fused with VQF" in text          # the fused run's own notes are in the report
