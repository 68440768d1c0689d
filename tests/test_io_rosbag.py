"""ROS bag reader: the real ROS1 bag, ROS2 bags (sqlite3, MCAP, a lone .mcap) written from it, broken files."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from conftest import shared

from ecompass import io
from ecompass.cli import main
from ecompass.errors import UserError
from ecompass.normalise import normalise

pytest.importorskip("rosbags")

BAG = "ros1/phidgets_imu_upside_down.bag"


@pytest.fixture(scope="module")
def ros1():
    return io.read(shared(BAG))


def test_ros1_bag_conventions_and_counts(ros1):
    assert ros1.format == "rosbag" and ros1.info["format_detail"] == "ROS1 bag"
    assert ros1.conventions == {"accel_convention": "specific-force", "accel_units": "m/s2", "mag_units": "tesla",
                                "frame": "z-up", "accel_axes": "x,y,z", "mag_axes": "x,y,z",
                                "gyro_units": "rad/s"}
    assert ros1.info["topics"] == {"accel": "/imu/data_raw", "mag": "/imu/mag"}
    assert ros1.info["messages"] == {"imu": 13964, "mag": 13964}
    # Every other magnetometer message is NaN (6974 valid, as in the CSV export); a quarter
    # of the valid ones repeat the previous value.
    d = ros1.info["dropped"]
    assert d["nan"] == 13964 - 6974 and d["gap"] == 0 and d["imu_nan"] == 0
    assert d["stale"] == 1733
    assert len(ros1) == 6974 - 1733
    assert ros1.info["rates_hz"]["accel"] == pytest.approx(250, abs=3)


def test_ros1_rows_equal_the_csv_export(ros1):
    csv = np.loadtxt(shared("ros1/phidgets_upside_down.csv"), delimiter=",", skiprows=1)
    gyr = np.loadtxt(shared("ros1/phidgets_upside_down_gyr.csv"), delimiter=",", skiprows=1)
    i = np.clip(np.searchsorted(csv[:, 0], ros1.t - 1e-4), 0, len(csv) - 1)
    assert np.abs(csv[i, 0] - ros1.t).max() < 1e-4          # same stamps
    np.testing.assert_allclose(ros1.accel / 9.80665, csv[i, 1:4], atol=1e-6)
    np.testing.assert_allclose(ros1.mag * 1e4, csv[i, 4:7], atol=1e-6)      # Tesla -> Gauss
    np.testing.assert_allclose(ros1.gyro, gyr[i, 1:4], atol=1e-6)


def test_upside_down_board_in_the_ros_frame(ros1):
    # REP-145: specific force, z up when level; this board lies upside down.
    assert np.median(ros1.accel[:, 2]) / 9.80665 == pytest.approx(-1.007, abs=0.005)
    n = normalise(ros1)
    assert n.conventions.frame == "z-up" and not n.conventions.detected
    assert np.median(n.down[:, 2]) == pytest.approx(1.007, abs=0.005)
    assert np.median(np.linalg.norm(n.mag, axis=1)) == pytest.approx(0.40, abs=0.05)


# ---------------------------------------------------------------- ROS2, written from the ROS1 bag

def _ros1_messages(limit=1500):
    from rosbags.highlevel import AnyReader

    out = []
    with AnyReader([Path(shared(BAG))]) as r:
        counts = {}
        for conn, ts, raw in r.messages():
            if counts.get(conn.topic, 0) >= limit:
                continue
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            out.append((conn.topic, ts, r.deserialize(raw, conn.msgtype)))
    return out


def _to_ros2(store, topic, msg, imu_topic_type, no_gyro=False):
    T = store.types
    Time = T["builtin_interfaces/msg/Time"]
    hdr = T["std_msgs/msg/Header"](stamp=Time(sec=msg.header.stamp.sec, nanosec=msg.header.stamp.nanosec),
                                   frame_id=msg.header.frame_id)
    V3 = T["geometry_msgs/msg/Vector3"]
    if hasattr(msg, "magnetic_field"):
        f = msg.magnetic_field
        return T["sensor_msgs/msg/MagneticField"](header=hdr, magnetic_field=V3(x=f.x, y=f.y, z=f.z),
                                                  magnetic_field_covariance=np.zeros(9))
    q = msg.orientation
    gcov = np.array(msg.angular_velocity_covariance, float)
    if no_gyro:
        gcov[0] = -1.0
    return T[imu_topic_type](
        header=hdr, orientation=T["geometry_msgs/msg/Quaternion"](x=q.x, y=q.y, z=q.z, w=q.w),
        orientation_covariance=np.array(msg.orientation_covariance, float),
        angular_velocity=V3(x=msg.angular_velocity.x, y=msg.angular_velocity.y, z=msg.angular_velocity.z),
        angular_velocity_covariance=gcov,
        linear_acceleration=V3(x=msg.linear_acceleration.x, y=msg.linear_acceleration.y,
                               z=msg.linear_acceleration.z),
        linear_acceleration_covariance=np.array(msg.linear_acceleration_covariance, float))


def write_ros2(path, messages, storage="sqlite3", extra_imu_topic=None, no_gyro=False):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.LATEST)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conns = {"/imu/data_raw": w.add_connection("/imu/data_raw", "sensor_msgs/msg/Imu", typestore=store),
                 "/imu/mag": w.add_connection("/imu/mag", "sensor_msgs/msg/MagneticField", typestore=store)}
        if extra_imu_topic:
            conns[extra_imu_topic] = w.add_connection(extra_imu_topic, "sensor_msgs/msg/Imu", typestore=store)
        for topic, ts, msg in messages:
            m2 = _to_ros2(store, topic, msg, "sensor_msgs/msg/Imu", no_gyro)
            kind = "sensor_msgs/msg/MagneticField" if topic == "/imu/mag" else "sensor_msgs/msg/Imu"
            raw = store.serialize_cdr(m2, kind)
            w.write(conns[topic], ts, raw)
            if extra_imu_topic and topic != "/imu/mag":
                w.write(conns[extra_imu_topic], ts, raw)
    return str(path)


@pytest.fixture(scope="module")
def ros2_msgs():
    return _ros1_messages()


@pytest.fixture(scope="module")
def ros1_head(ros1, ros2_msgs):
    """The ROS1 reader's rows within the span the ROS2 copies hold."""
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for _, _, m in ros2_msgs]
    end = max(stamps) - ros1.info["t0_s"]
    return ros1.subset(ros1.t <= end + 1e-9)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_rosbag2_folders_read_like_the_ros1_bag(tmp_path, ros2_msgs, ros1_head, storage):
    bag = write_ros2(tmp_path / f"bag_{storage}", ros2_msgs, storage=storage)
    rec = io.read(bag)
    assert rec.info["format_detail"] == "rosbag2 recording"
    assert rec.conventions["mag_units"] == "tesla" and rec.conventions["frame"] == "z-up"
    np.testing.assert_allclose(rec.t, ros1_head.t, atol=1e-6)
    np.testing.assert_allclose(rec.mag, ros1_head.mag, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec.accel, ros1_head.accel, atol=1e-9)
    np.testing.assert_allclose(rec.gyro, ros1_head.gyro, atol=1e-9)
    # The storage file inside the folder opens the folder.
    inner = next(p for p in Path(bag).iterdir() if p.suffix in (".db3", ".mcap"))
    assert len(io.read(str(inner))) == len(rec)


def test_a_lone_mcap_file(tmp_path, ros2_msgs, ros1_head):
    bag = write_ros2(tmp_path / "m", ros2_msgs, storage="mcap")
    lone = tmp_path / "alone.mcap"
    shutil.copy(next(Path(bag).glob("*.mcap")), lone)
    rec = io.read(str(lone))
    assert rec.info["format_detail"] == "ROS2 MCAP file"
    np.testing.assert_allclose(rec.mag, ros1_head.mag, atol=1e-12)


def test_topic_choice_with_several_imu_topics(tmp_path, ros2_msgs):
    bag = write_ros2(tmp_path / "two", ros2_msgs[:600], extra_imu_topic="/imu/data")
    with pytest.raises(UserError, match=r"several sensor_msgs/Imu topics \(/imu/data, /imu/data_raw\); "
                                        r"choose one with --imu-topic"):
        io.read(bag)
    rec = io.read(bag, imu_topic="/imu/data")
    assert rec.info["topics"]["accel"] == "/imu/data"
    with pytest.raises(UserError, match=r"--imu-topic /imu/nope: no such topic"):
        io.read(bag, imu_topic="/imu/nope")
    with pytest.raises(UserError, match=r"--mag-topic /imu/data: that topic is not sensor_msgs/MagneticField"):
        io.read(bag, imu_topic="/imu/data", mag_topic="/imu/data")


def test_gyro_marked_not_provided_is_left_out(tmp_path, ros2_msgs):
    rec = io.read(write_ros2(tmp_path / "ng", ros2_msgs[:600], no_gyro=True))
    assert rec.gyro is None


@pytest.mark.parametrize("how", ["truncated", "cut-half", "garbage", "bad-after-magic", "empty-folder"])
def test_broken_bags_give_one_line_errors(tmp_path, capsys, how):
    src = open(shared(BAG), "rb").read()
    noise = bytes(np.random.default_rng(5).integers(0, 256, 3000, dtype=np.uint8))
    if how == "empty-folder":
        p = tmp_path / "folder"
        p.mkdir()
        (p / "metadata.yaml").write_text("not: [a rosbag2")
    else:
        p = tmp_path / f"{how}.bag"
        p.write_bytes({"truncated": src[:1000], "cut-half": src[: len(src) // 2], "garbage": noise,
                       "bad-after-magic": b"#ROSBAG V2.0\n" + noise}[how])
    code = main(["heading", str(p), "-o", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and str(p) in err and "Traceback" not in err
