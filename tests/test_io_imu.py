"""The full-rate IMU stream (Recording.imu) and gyro units from the log readers."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import shared

from ecompass import io
from ecompass.io.align import align, to_recording
from ecompass.recording import ImuStream


def test_imu_stream_keeps_the_imu_samples_on_the_recording_origin():
    t_imu = 5.0 + np.arange(0.0, 1.0, 0.004)                   # 250 Hz from t = 5 s
    accel = np.column_stack([t_imu, -t_imu, np.full_like(t_imu, -9.8)])
    gyro = np.column_stack([np.sin(t_imu), np.cos(t_imu), t_imu])
    accel[10] = np.nan                                         # a non-reading IMU row is not in the stream
    t_mag = 5.0 + np.arange(0.002, 0.99, 0.01)
    mag = np.column_stack([np.sin(t_mag), np.cos(t_mag), 0.4 + t_mag])
    rec = to_recording("x.ulg", "test", align(t_mag, mag, t_imu, accel, gyro), {}, {})
    assert rec.conventions["gyro_units"] == "rad/s"
    imu = rec.imu
    assert len(imu) == len(t_imu) - 1
    keep = np.ones(len(t_imu), bool)
    keep[10] = False
    # Same origin: Recording.t starts at the first magnetometer sample, 2 ms after the first IMU one.
    np.testing.assert_allclose(imu.t, t_imu[keep] - t_mag[0], atol=1e-12)
    assert imu.t[0] == pytest.approx(-0.002)
    np.testing.assert_array_equal(imu.accel, accel[keep])
    np.testing.assert_array_equal(imu.gyro, gyro[keep])
    # The stream is what the aligned rows were interpolated from.
    np.testing.assert_allclose(np.interp(rec.t, imu.t, imu.accel[:, 0]), rec.accel[:, 0], atol=1e-12)


def test_without_gyro_there_are_no_gyro_units():
    t = np.arange(20) * 0.01
    mag = np.column_stack([np.arange(20.0), np.ones(20), np.ones(20)])
    rec = to_recording("x.log", "test", align(t, mag, t, np.tile([0, 0, 1.0], (20, 1))), {}, {})
    assert rec.imu.gyro is None and "gyro_units" not in rec.conventions


def test_subset_keeps_the_whole_stream_and_between_crops_it():
    s = ImuStream(np.arange(10.0), np.ones((10, 3)), np.zeros((10, 3)))
    b = s.between(2.0, 4.5)
    np.testing.assert_array_equal(b.t, [2.0, 3.0, 4.0])
    assert b.gyro.shape == (3, 3)


def test_ulog_imu_is_sensor_combined_at_its_own_rate():
    from pyulog import ULog

    rec = io.read(shared("px4/sample.ulg"))
    d = ULog(shared("px4/sample.ulg"), message_name_filter_list=["sensor_combined"]).get_dataset(
        "sensor_combined").data
    ts = d["timestamp"].astype(np.int64) + d["accelerometer_timestamp_relative"].astype(np.int64)
    assert rec.conventions["gyro_units"] == "rad/s"
    imu = rec.imu
    assert len(imu) == len(np.unique(ts))
    assert 1.0 / np.median(np.diff(imu.t)) == pytest.approx(248, rel=0.05)
    assert len(imu) > 2 * len(rec)
    np.testing.assert_allclose(imu.t + rec.info["t0_s"], np.unique(ts) * 1e-6, atol=1e-9)
    first = np.unique(ts, return_index=True)[1]
    np.testing.assert_array_equal(imu.gyro[:, 2], d["gyro_rad[2]"][first])
    np.testing.assert_array_equal(imu.accel[:, 0], d["accelerometer_m_s2[0]"][first])
    assert np.all(np.diff(imu.t) > 0)
    assert imu.t[0] <= rec.t[0] and imu.t[-1] >= rec.t[-1]


def test_ros_imu_stream_is_every_imu_message():
    rec = io.read(shared("ros1/phidgets_imu_upside_down.bag"))
    assert rec.conventions["gyro_units"] == "rad/s"
    assert rec.imu is not None and rec.imu.gyro is not None
    assert len(rec.imu) == rec.info["messages"]["imu"] - rec.info["dropped"]["imu_nan"]
    assert len(rec.imu) > 1.9 * len(rec)       # every other magnetometer message is NaN


def test_tables_have_no_imu_stream(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("t,ax,ay,az,mx,my,mz,gx,gy,gz\n" + "\n".join(
        f"{k * 0.01},0,0,1,{0.2 + k * 1e-3},0,0.4,0.1,0,0" for k in range(20)) + "\n")
    rec = io.read(str(p))
    assert rec.imu is None and rec.gyro is not None
