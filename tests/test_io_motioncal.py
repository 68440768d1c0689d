"""MotionCal serial captures: parsing, skipped lines, and calibrating as well as the same data in CSV."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import shared

from ecompass import io, pipeline
from ecompass.cli import main
from ecompass.errors import UserError
from ecompass.evaluate import heading_error, wrap180, x_axis_elevation_deg
from ecompass.io.motioncal import parse_lines
from ecompass.normalise import normalise


def test_parse_known_lines_and_count_what_is_skipped():
    lines = ["", "Adafruit MotionCal firmware, booting...", "\x00\xfe\x13garbage",
             "Raw:8192,0,-8192,16,-32,0,250,-120,400",
             "Raw:1,2,3,4",                                   # cut in the middle
             "Raw:1,2,3,4,5,6,7,8,99999",                     # out of int16 range
             "Cal1:0.00,0.00,0.00,0.00,0.00,0.00,1.0,2.0,3.0,45.0",
             "Cal2:1,0,0,0,1,0,0,0,1",
             "Raw:1,2,3Raw:-1,-2,-3,0,0,0,10,20,30",          # a cut record glued to a full one
             "12:00:01.250 -> Raw: 0, 0, 8192, 0, 0, 0, 1, 2, 3"]
    counts, stamps, skipped = parse_lines(lines)
    np.testing.assert_array_equal(counts, [[8192, 0, -8192, 16, -32, 0, 250, -120, 400],
                                           [-1, -2, -3, 0, 0, 0, 10, 20, 30],
                                           [0, 0, 8192, 0, 0, 0, 1, 2, 3]])
    assert skipped == {"garbage": 2, "partial": 2, "echo": 2}
    assert np.isnan(stamps[0]) and stamps[2] == pytest.approx(12 * 3600 + 1.25)


def test_units_and_terminal_time_stamps(tmp_path):
    p = tmp_path / "cap.txt"
    rows = []
    for k in range(40):
        hh, rest = divmod(86399.5 + 0.02 * k, 3600)        # crosses midnight
        mm, ss = divmod(rest, 60)
        stamp = f"{int(hh) % 24:02d}:{int(mm):02d}:{ss:06.3f}"
        rows.append(f"{stamp} -> Raw:0,0,8192,160,0,-16,{450 + k},0,-300")
    p.write_text("\n".join(rows) + "\n")
    rec = io.read(str(p))
    assert rec.format == "motioncal" and rec.has_time
    assert rec.conventions == {"accel_units": "g", "mag_units": "ut", "gyro_units": "rad/s"}
    np.testing.assert_allclose(np.diff(rec.t), 0.02, atol=1e-9)
    np.testing.assert_allclose(rec.accel[0], [0, 0, 1.0])
    np.testing.assert_allclose(rec.gyro[0], np.radians([10.0, 0, -1.0]))
    np.testing.assert_allclose(rec.mag[0], [45.0, 0, -30.0])
    assert rec.info["skipped_lines"] == 0 and rec.info["rates_hz"]["mag"] == pytest.approx(50.0)


def test_a_capture_without_any_complete_record_is_a_one_line_error(tmp_path, capsys):
    p = tmp_path / "cut.txt"
    p.write_text("booting\nRaw:1,2,3,4,5\nRaw:1,2,3,4,5,6,7,8\n")
    with pytest.raises(UserError, match=r"cut\.txt: no complete MotionCal 'Raw:' line"):
        io.read(str(p))
    p2 = tmp_path / "short.txt"
    p2.write_text("Raw:1,2,3,4,5,6,7,8,9\nRaw:1,2,3,4,5,6,7,8,10\n")
    assert main(["heading", str(p2), "-o", str(tmp_path / "o.csv")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(p2) in err and "truncated" in err


@pytest.fixture(scope="module")
def broad_pair(tmp_path_factory):
    """Real BROAD data (every 4th row) as CSV and as a MotionCal capture of int16 counts with noise lines."""
    step = 4
    c = np.loadtxt(shared("broad/01_undisturbed_slow_rotation_A.csv"), delimiter=",", skiprows=1)[::step]
    g = np.loadtxt(shared("broad/01_undisturbed_slow_rotation_A_gyr.csv"), delimiter=",", skiprows=1)[::step]
    base = tmp_path_factory.mktemp("mc")
    csv = base / "broad.csv"
    np.savetxt(csv, c, delimiter=",", header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.6f")
    counts = np.column_stack([np.round(c[:, 1:4] * 8192), np.round(np.degrees(g[:, 1:4]) * 16),
                              np.round(c[:, 4:7] * 1000)]).astype(int)        # G -> 0.1 uT counts
    assert np.abs(counts).max() < 32768
    lines = ["", "MotionCal sensor sketch v2", "\x00\xff\xfe\x80 baud switch noise", "Raw:12,-4"]
    n_noise = {"garbage": 2, "partial": 1, "echo": 0}
    for k, r in enumerate(counts):
        lines.append("Raw:" + ",".join(map(str, r)))
        if k % 500 == 7:
            lines.append("Raw:" + ",".join(map(str, r[:5])))
            n_noise["partial"] += 1
        if k % 900 == 3:
            lines.append("Cal1:0.000,0.000,0.000,0.000,0.000,0.000,0.000,0.000,0.000,45.000")
            n_noise["echo"] += 1
    cap = base / "broad_motioncal.txt"
    cap.write_bytes("\r\n".join(lines).encode("latin-1") + b"\r\n")
    return str(csv), str(cap), len(counts), n_noise, step


def test_capture_parses_every_record_and_reports_the_skipped_lines(broad_pair):
    _, cap, n, noise, _ = broad_pair
    rec = io.read(cap)
    assert rec.info["skipped"] == noise and rec.info["skipped_lines"] == sum(noise.values())
    d = rec.info["dropped"]
    assert len(rec) + d["stale"] + d["nan"] + d["gap"] == n
    assert not rec.has_time and rec.t[0] == 0


def test_capture_calibrates_as_well_as_the_same_data_in_csv(broad_pair):
    csv, cap, _, _, step = broad_pair
    rc, rm = io.read(csv), io.read(cap)
    nc, nm = normalise(rc), normalise(rm)
    # The accelerometer sign and frame are detected in both (the protocol does not fix them).
    assert nm.conventions.accel_convention == nc.conventions.accel_convention == "specific-force"
    cal_c = pipeline.calibrate(nc, model="full").calibration
    cal_m = pipeline.calibrate(nm, model="full").calibration
    np.testing.assert_allclose(cal_m.offset, cal_c.offset, atol=0.004)       # a few 0.1 uT counts
    np.testing.assert_allclose(cal_m.matrix, cal_c.matrix, atol=0.02)
    hc = pipeline.compute_heading(nc, cal_c).heading_deg
    hm = pipeline.compute_heading(nm, cal_m).heading_deg
    row = np.round(rm.t).astype(int)              # t of a capture without time stamps is the record number
    truth = np.genfromtxt(shared("broad/01_undisturbed_slow_rotation_A_truth.csv"), delimiter=",",
                          names=True)[::step]
    q = np.column_stack([truth["qw"], truth["qx"], truth["qy"], truth["qz"]])
    usable = np.abs(x_axis_elevation_deg(q)) < 30.0                # heading of +x is defined
    diff = wrap180(hm - hc[row])
    diff = diff[usable[row] & np.isfinite(diff)]
    assert np.sqrt(np.mean(diff ** 2)) < 1.0
    assert np.percentile(np.abs(diff), 99) < 3.0
    e_csv = heading_error(hc, truth["heading_x_deg"], usable)
    e_cap = heading_error(hm, truth["heading_x_deg"][row], usable[row])
    assert abs(e_cap.rms - e_csv.rms) < 0.5, (e_cap.line(), e_csv.line())
