"""PX4 ULog reader: the real pyulog sample, instances and topics, and broken files."""
from __future__ import annotations

import struct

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
                               "frame": "z-down", "accel_axes": "x,y,z", "mag_axes": "x,y,z"}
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

_TYPES = {"uint64_t": "Q", "uint32_t": "I", "float": "f"}


def write_ulog(path, topics, params=None):
    """A minimal ULog (format version 1): header, flag bits, parameters, formats, subscriptions, data.

    ``topics``: list of ``(name, multi_id, [(type, field)], rows)`` with rows starting with the timestamp.
    """
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", 0))

    def msg(kind, payload):
        out.extend(struct.pack("<HB", len(payload), ord(kind)) + payload)

    msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    for k, v in (params or {}).items():
        key = (("int32_t " if isinstance(v, int) else "float ") + k).encode()
        msg("P", bytes([len(key)]) + key + struct.pack("<i" if isinstance(v, int) else "<f", v))
    seen = set()
    for name, _, fields, _ in topics:
        if name not in seen:
            msg("F", (name + ":" + "".join(f"{t} {f};" for t, f in fields)).encode())
            seen.add(name)
    events = []
    for i, (name, mid, fields, rows) in enumerate(topics):
        msg("A", struct.pack("<BH", mid, i) + name.encode())
        code = "<" + "".join(_TYPES[t] for t, _ in fields)
        events += [(r[0], i, struct.pack(code, *r)) for r in rows]
    for _, i, payload in sorted(events, key=lambda e: (e[0], e[1])):
        msg("D", struct.pack("<H", i) + payload)
    path.write_bytes(bytes(out))
    return str(path)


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
    # sensor_mag is in the sensor frame: the reader says which rotation PX4 would still apply.
    assert any("CAL_MAG1_ROT=2" in n for n in r1.info["notes"])
    assert not any("CAL_MAG0_ROT" in n for n in r0.info["notes"])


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
