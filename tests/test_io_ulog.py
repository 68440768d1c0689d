"""PX4 ULog reader: the real pyulog sample, instances and topics, and broken files."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import shared

from ecompass import io
from ecompass.cli import main
from ecompass.errors import UserError
from ecompass.evaluate import heading_error

pytest.importorskip("pyulog")


@pytest.fixture(scope="module")
def px4():
    return io.read(shared("px4/sample.ulg"))


def _pyulog_sensor_combined(path):
    from pyulog import ULog

    d = ULog(path, message_name_filter_list=["sensor_combined"]).get_dataset("sensor_combined").data
    return d


def test_conventions_and_counts_of_the_real_log(px4):
    assert px4.format == "ulog"
    assert px4.conventions == {"accel_convention": "specific-force", "accel_units": "m/s2", "mag_units": "gauss",
                               "frame": "z-down", "accel_axes": "x,y,z", "mag_axes": "x,y,z",
                               "gyro_units": "rad/s"}
    info = px4.info
    # 6759 new magnetometer samples; 762 repeat the previous value under a new time stamp,
    # 7 fall before the first IMU sample or in IMU gaps.
    assert info["dropped"] == {"nan": 0, "stale": 762, "gap": 7, "imu_nan": 0}
    assert len(px4) == 6759 - 762 - 7
    assert info["rates_hz"]["accel"] == pytest.approx(248, abs=1.5)
    assert info["rates_hz"]["mag"] == pytest.approx(98, abs=1.0)
    assert info["duration_s"] == pytest.approx(68.8, abs=0.2)
    assert info["topics"] == {"mag": "sensor_combined[0]", "accel": "sensor_combined"}
    assert px4.gyro is not None and px4.has_time
    assert np.all(np.diff(px4.t) > 0) and px4.t[0] == 0.0


def test_every_row_is_a_magnetometer_sample_of_the_csv_export(px4):
    from scipy.spatial import cKDTree

    csv = np.loadtxt(shared("px4/sample_ulg.csv"), delimiter=",", skiprows=1)
    dist, _ = cKDTree(csv[:, 4:7]).query(px4.mag)
    assert dist.max() < 2e-6                      # the CSV keeps 6 decimals
    # Level, z down, specific force: about -1 g on z.
    assert np.median(px4.accel[:, 2]) / 9.80665 == pytest.approx(-0.98, abs=0.02)


def test_accelerometer_is_interpolated_at_the_magnetometer_time(px4):
    d = _pyulog_sensor_combined(shared("px4/sample.ulg"))
    t_acc = (d["timestamp"].astype(np.int64) + d["accelerometer_timestamp_relative"].astype(np.int64)) * 1e-6
    t_abs = px4.t + px4.info["t0_s"]
    for j in range(3):
        want = np.interp(t_abs, t_acc, d[f"accelerometer_m_s2[{j}]"])
        np.testing.assert_allclose(px4.accel[:, j], want, atol=1e-9)
    # The magnetometer time is the IMU row time plus magnetometer_timestamp_relative (negative here).
    t_mag = (d["timestamp"].astype(np.int64) + d["magnetometer_timestamp_relative"].astype(np.int64)) * 1e-6
    assert np.all(np.isin(np.round(t_abs * 1e6), np.round(t_mag * 1e6)))


def test_heading_end_to_end_agrees_with_the_onboard_estimator(tmp_path, capsys):
    out = tmp_path / "h.csv"
    assert main(["heading", shared("px4/sample.ulg"), "-o", str(out)]) == 0
    h = np.genfromtxt(out, delimiter=",", names=True)
    ref = np.genfromtxt(shared("px4/sample_ulg_ref_estimator.csv"), delimiter=",", names=True)
    rec = io.read(shared("px4/sample.ulg"))
    d = _pyulog_sensor_combined(shared("px4/sample.ulg"))
    t_ref = ref["t"] + d["timestamp"][0] * 1e-6           # the export's t = 0 is the first sensor_combined row
    unwrapped = np.degrees(np.unwrap(np.radians(ref["heading_x_deg"])))
    ref_at = np.interp(h["t"] + rec.info["t0_s"], t_ref, unwrapped) % 360.0
    err = heading_error(h["heading_deg"], ref_at)
    assert err.n > 5900
    assert err.rms < 2.5, err.line()
    assert abs(err.offset) < 1.0, err.line()


def _cli_error(capsys, argv):
    code = main(argv)
    err = capsys.readouterr().err.strip()
    return code, err


@pytest.mark.parametrize("how", ["truncated", "garbage", "empty", "header-only"])
def test_broken_files_give_one_line_errors(tmp_path, capsys, how):
    src = open(shared("px4/sample.ulg"), "rb").read()
    p = tmp_path / f"{how}.ulg"
    data = {"truncated": src[:1000], "garbage": bytes(np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8)),
            "empty": b"", "header-only": src[:16]}[how]
    p.write_bytes(data)
    code, err = _cli_error(capsys, ["heading", str(p), "-o", str(tmp_path / "o.csv")])
    assert code == 2
    assert len(err.splitlines()) == 1 and str(p) in err and "Traceback" not in err
    assert not (tmp_path / "o.csv").exists()


# ---------------------------------------------------------------- newer-PX4 topics, written here

from ulog_writer import write_ulog  # noqa: E402  (shared with the fleet tests)


XYZ = [("uint64_t", "timestamp"), ("uint32_t", "device_id"), ("float", "x"), ("float", "y"), ("float", "z")]
VMAG = [("uint64_t", "timestamp"), ("float", "magnetometer_ga[0]"), ("float", "magnetometer_ga[1]"),
        ("float", "magnetometer_ga[2]")]


def _newer_log(tmp_path, with_vehicle_mag=False):
    t_acc = np.arange(1, 2001) * 4000          # 250 Hz for 8 s, microseconds
    t_mag = np.arange(1, 801) * 10000 + 1234   # 100 Hz
    acc = [(int(t), 1, 0.1, -0.2, -9.8) for t in t_acc]
    mag0 = [(int(t), 2, 0.2, 0.01 * np.sin(t * 1e-6), 0.4) for t in t_mag]
    mag1 = [(int(t), 3, -0.1, 0.3 + 0.01 * np.cos(t * 1e-6), 0.45) for t in t_mag]
    topics = [("sensor_accel", 0, XYZ, acc), ("sensor_mag", 0, XYZ, mag0), ("sensor_mag", 1, XYZ, mag1)]
    if with_vehicle_mag:
        topics.append(("vehicle_magnetometer", 0, VMAG, [(int(t), 0.21, 0.001 * (t % 7), 0.41) for t in t_mag]))
    return write_ulog(tmp_path / "newer.ulg", topics, {"CAL_MAG1_ROT": 2, "SENS_BOARD_ROT": 0})


def test_sensor_mag_instances_are_selected_with_instance(tmp_path):
    p = _newer_log(tmp_path)
    r0 = io.read(p)
    assert r0.info["topics"] == {"mag": "sensor_mag[0]", "accel": "sensor_accel"}
    assert len(r0) == 800 - 1                       # the last one is after the last IMU sample
    assert r0.info["dropped"]["gap"] == 1
    np.testing.assert_allclose(r0.mag[:, 0], 0.2, atol=1e-6)
    np.testing.assert_allclose(r0.accel, np.tile([0.1, -0.2, -9.8], (len(r0), 1)), atol=1e-5)
    r1 = io.read(p, instance=1)
    assert r1.info["topics"]["mag"] == "sensor_mag[1]"
    np.testing.assert_allclose(r1.mag[:, [0, 2]], np.tile([-0.1, 0.45], (len(r1), 1)), atol=1e-6)
    # CAL_MAG1_ROT is set but no CAL_MAGn_ID names device 3: PX4's slot for it is unknown,
    # so the raw axes are kept (checked above) and the note says how to override.
    note = next(n for n in r1.info["notes"] if n.startswith("sensor_mag[1] device 3:"))
    assert "rotation unknown" in note and "--mag-axes" in note
    assert not any("CAL_MAG0_ROT" in n for n in r0.info["notes"])
    # The accelerometer (internal: no CAL_ACCn slot) gets SENS_BOARD_ROT = 0, so only the
    # magnetometer is off the body axes, and the reader says so.
    assert ("sensor_accel[0] device 1: rotated into body FRD by SENS_BOARD_ROT = 0 (ROTATION_NONE; internal, "
            "assumed: no CAL_ACCn_ID equals the device id)") in r1.info["notes"]
    assert any("accelerometer is in body axes but the magnetometer is not" in n for n in r1.info["notes"])


def test_vehicle_magnetometer_is_preferred_and_topics_can_be_forced(tmp_path):
    p = _newer_log(tmp_path, with_vehicle_mag=True)
    rec = io.read(p)
    assert rec.info["topics"]["mag"] == "vehicle_magnetometer[0]"
    forced = io.read(p, mag_topic="sensor_mag")
    assert forced.info["topics"]["mag"] == "sensor_mag[0]"
    with pytest.raises(UserError, match=r"newer\.ulg: --mag-topic 'sensor_gps'"):
        io.read(p, mag_topic="sensor_gps")


def test_missing_instance_lists_the_ones_there(tmp_path):
    p = _newer_log(tmp_path)
    with pytest.raises(UserError, match=r"no magnetometer instance 3 \(sensor_mag instances 0, 1\)"):
        io.read(p, instance=3)
    with pytest.raises(UserError, match="instance"):
        io.read(shared("px4/sample.ulg"), instance=1)


# ---------------------------------------------------------------- PX4 sensor rotations

# Independently written sensor-to-body matrices, v_body = R @ v_sensor (PX4 applies
# get_rot_matrix(rotation) to the raw reading this way). ROTATION_YAW_90: the sensor's +x
# axis points along body +y (right), so a field along sensor x reads as body y.
YAW_90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
ROLL_180 = np.diag([1.0, -1.0, -1.0])                 # upside down: y and z flip
KNOWN = {
    0: ("ROTATION_NONE", np.eye(3)),
    2: ("ROTATION_YAW_90", YAW_90),
    4: ("ROTATION_YAW_180", np.diag([-1.0, -1.0, 1.0])),
    6: ("ROTATION_YAW_270", YAW_90.T),
    8: ("ROTATION_ROLL_180", ROLL_180),
    10: ("ROTATION_ROLL_180_YAW_90", np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], float)),
    12: ("ROTATION_PITCH_180", np.diag([-1.0, 1.0, -1.0])),
    16: ("ROTATION_ROLL_90", np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)),
    18: ("ROTATION_ROLL_90_YAW_90", np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]], float)),
    24: ("ROTATION_PITCH_90", np.array([[0, 0, 1], [0, 1, 0], [-1, 0, 0]], float)),
    1: ("ROTATION_YAW_45", np.array([[1, -1, 0], [1, 1, 0], [0, 0, np.sqrt(2)]]) / np.sqrt(2)),
    38: ("ROTATION_ROLL_90_PITCH_68_YAW_293", None),
}


@pytest.mark.parametrize("index", sorted(KNOWN))
def test_px4_rotation_table_against_known_matrices(index):
    from ecompass.io.px4_rotation import rotation_matrix, rotation_name

    name, want = KNOWN[index]
    assert rotation_name(index) == name
    got = rotation_matrix(index)
    if want is not None:
        np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_allclose(got @ got.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(got) == pytest.approx(1.0)


def test_px4_rotation_table_is_complete_and_unknown_indices_raise():
    from ecompass.io.px4_rotation import ROTATIONS, rotation_matrix

    assert sorted(ROTATIONS) == list(range(48))
    assert len({v[0] for v in ROTATIONS.values()}) == 48          # names are distinct
    for bad in (-1, 48):
        with pytest.raises(KeyError):
            rotation_matrix(bad)


MAG_DEV = 396809
ACC_DEV = 1310988


def _rotated_log(tmp_path, params, mag_dev=MAG_DEV, mag_extra=None):
    """Body-frame truth turned into sensor-frame raw with the inverse of PX4's rotations.

    The magnetometer is mounted ROTATION_YAW_90 (when external) and the board ROTATION_ROLL_180;
    ``mag_extra`` adds fields (e.g. ``is_external``) to sensor_mag.
    """
    t = np.arange(1, 401) * 10000                     # 100 Hz, microseconds
    s = t * 1e-6
    mag_body = np.column_stack([0.2 * np.cos(s), 0.2 * np.sin(s), 0.4 + 0.01 * s])
    acc_body = np.column_stack([0.5 * np.sin(s), -0.3 * np.cos(s), -9.7 + 0.01 * s])
    mag_R = ROLL_180 if params.get("CAL_MAG0_ROT", 2) == -1 else YAW_90
    mag_raw = mag_body @ mag_R                        # rows of R.T @ v: the sensor-frame reading
    acc_raw = acc_body @ ROLL_180
    # The accelerometer is sampled at the magnetometer times (plus one row each side), so the
    # interpolated value at a magnetometer time is the stored sample itself.
    t_acc = np.r_[t[0] - 5000, t, t[-1] + 5000]
    acc_rows = np.vstack([acc_raw[:1], acc_raw, acc_raw[-1:]])
    fields = XYZ + [f for f, _ in (mag_extra or [])]
    mag_rows = [(int(ti), mag_dev, *map(float, m), *[v for _, v in (mag_extra or [])])
                for ti, m in zip(t, mag_raw)]
    acc = [(int(ti), ACC_DEV, *map(float, a)) for ti, a in zip(t_acc, acc_rows)]
    p = write_ulog(tmp_path / "rot.ulg", [("sensor_accel", 0, XYZ, acc), ("sensor_mag", 0, fields, mag_rows)],
                   params)
    # Truth as stored: float32 raw mapped back exactly (a quarter turn is a signed permutation).
    f32 = lambda a: a.astype(np.float32).astype(float)  # noqa: E731
    return p, t * 1e-6, f32(mag_raw) @ mag_R.T, f32(acc_raw) @ ROLL_180.T


def test_sensor_mag_and_accel_are_rotated_into_body_frd(tmp_path):
    params = {"CAL_MAG0_ID": MAG_DEV, "CAL_MAG0_ROT": 2, "SENS_BOARD_ROT": 8,
              "CAL_ACC0_ID": ACC_DEV, "CAL_ACC0_ROT": -1}
    p, t, mag_body, acc_body = _rotated_log(tmp_path, params)
    rec = io.read(p)
    assert rec.info["topics"] == {"mag": "sensor_mag[0]", "accel": "sensor_accel"}
    assert len(rec) == len(t)
    np.testing.assert_allclose(rec.mag, mag_body, atol=1e-6)
    np.testing.assert_allclose(rec.accel, acc_body, atol=1e-6)
    notes = rec.info["notes"]
    assert "sensor_mag[0] device 396809: rotated into body FRD by CAL_MAG0_ROT = 2 (ROTATION_YAW_90; external)" \
        in notes
    assert ("sensor_accel[0] device 1310988: rotated into body FRD by SENS_BOARD_ROT = 8 "
            "(ROTATION_ROLL_180; internal: CAL_ACC0_ROT = -1)") in notes
    assert any("before its CAL_MAG* calibration" in n and "not applied" in n for n in notes)
    assert not any("body axes but" in n for n in notes)
    # The raw field really was off the body axes: without the rotation it would not match.
    assert np.abs(rec.mag - mag_body @ YAW_90).max() > 0.1          # mag_body @ YAW_90: the raw rows


def test_internal_magnetometer_uses_the_board_rotation(tmp_path):
    # A device id above 2^31 is stored by PX4 as a negative int32 parameter.
    dev = 2**31 + 777
    params = {"CAL_MAG0_ID": dev - 2**32, "CAL_MAG0_ROT": -1, "SENS_BOARD_ROT": 8}
    p, _, mag_body, acc_body = _rotated_log(tmp_path, params, mag_dev=dev)
    rec = io.read(p)
    np.testing.assert_allclose(rec.mag, mag_body, atol=1e-6)
    np.testing.assert_allclose(rec.accel, acc_body, atol=1e-6)
    assert (f"sensor_mag[0] device {dev}: rotated into body FRD by SENS_BOARD_ROT = 8 "
            "(ROTATION_ROLL_180; internal: CAL_MAG0_ROT = -1)") in rec.info["notes"]


def test_is_external_field_decides_internal_without_a_slot(tmp_path):
    # Newer sensor_mag logs is_external; an internal magnetometer needs no CAL_MAGn slot.
    params = {"CAL_MAG0_ROT": -1, "SENS_BOARD_ROT": 8}
    p, _, mag_body, _ = _rotated_log(tmp_path, params, mag_extra=[(("bool", "is_external"), False)])
    rec = io.read(p)
    np.testing.assert_allclose(rec.mag, mag_body, atol=1e-6)
    assert (f"sensor_mag[0] device {MAG_DEV}: rotated into body FRD by SENS_BOARD_ROT = 8 "
            "(ROTATION_ROLL_180; internal: sensor_mag.is_external is false)") in rec.info["notes"]


def test_unknown_magnetometer_slot_keeps_the_raw_axes_and_says_how_to_override(tmp_path):
    params = {"CAL_MAG0_ID": 12345, "CAL_MAG0_ROT": 2, "SENS_BOARD_ROT": 8}
    p, _, mag_body, acc_body = _rotated_log(tmp_path, params)
    rec = io.read(p)
    np.testing.assert_allclose(rec.mag, mag_body @ YAW_90, atol=1e-6)     # raw = R.T @ body, unrotated
    np.testing.assert_allclose(rec.accel, acc_body, atol=1e-6)
    note = next(n for n in rec.info["notes"] if n.startswith(f"sensor_mag[0] device {MAG_DEV}:"))
    assert "rotation unknown" in note and "CAL_MAGn_ID" in note and "--mag-axes" in note
    assert any("accelerometer is in body axes but the magnetometer is not: give --mag-axes" in n
               for n in rec.info["notes"])


def test_vehicle_magnetometer_note_says_px4_calibrated_it(tmp_path):
    rec = io.read(_newer_log(tmp_path, with_vehicle_mag=True))
    assert any("vehicle_magnetometer instance 0" in n and "already calibrated by PX4" in n
               for n in rec.info["notes"])


def test_a_log_cut_short_says_it_ends_early(tmp_path):
    src = open(shared("px4/sample.ulg"), "rb").read()
    p = tmp_path / "cut.ulg"
    p.write_bytes(src[: len(src) // 10])
    rec = io.read(str(p))
    assert 0 < len(rec) < 1000
    assert rec.info["warnings"] and "the log ends early" in rec.info["warnings"][0]
    assert any("ends early" in n for n in rec.info["notes"])
    assert io.read(shared("px4/sample.ulg")).info["warnings"] == []
