"""Mixed rates: the filter runs at the IMU rate, each magnetometer sample placed by its own time."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("vqf")

from conftest import shared  # noqa: E402
from ecompass import fuse, heading_run  # noqa: E402
from ecompass.evaluate import wrap180  # noqa: E402
from synth import earth_field, true_heading_deg  # noqa: E402


def _yaw(t):
    """Yaw (degrees) and its rate (rad/s): 10 s at rest, then swings of +-90 deg at 0.25 Hz."""
    w = 2 * np.pi * 0.25
    on = t >= 10.0
    yaw = np.where(on, 90.0 * np.sin(w * (t - 10.0)), 0.0)
    rate = np.where(on, np.radians(90.0) * w * np.cos(w * (t - 10.0)), 0.0)
    return yaw, rate


def _turn(t):
    return Rotation.from_euler("Z", _yaw(t)[0][:, None], degrees=True)


@pytest.mark.parametrize("mode", ["offline", "online"])
def test_magnetometer_samples_are_placed_by_their_own_times(mode):
    t_imu = np.arange(0.0, 40.0, 0.004)                       # 250 Hz
    t_mag = np.arange(0.0013, 40.0, 0.0104)                   # 96 Hz, its own clock phase
    rot_i, rot_m = _turn(t_imu), _turn(t_mag)
    down_i = rot_i.inv().apply([0, 0, 1.0])
    gyro_i = np.zeros((len(t_imu), 3))
    gyro_i[:, 2] = _yaw(t_imu)[1]
    mag = rot_m.inv().apply(earth_field(0.5, 60.0))
    down_m = rot_m.inv().apply([0, 0, 1.0])
    res = fuse(t_mag, down_m, mag, None, imu=(t_imu, down_i, gyro_i), mode=mode)
    assert res.rate_hz == pytest.approx(250.0, rel=1e-6)
    assert "ran at the IMU rate, 250 Hz" in res.messages[0] and "96 Hz" in res.messages[0]
    late = t_mag > 25.0
    err = wrap180(res.heading_deg[late] - true_heading_deg(rot_m[late]))
    assert np.sqrt(np.mean(err ** 2)) < 0.5
    # The IMU stamped 50 ms late against the magnetometer (as an index-based alignment would place it):
    # up to 7 deg of lag while swinging.
    wrong = fuse(t_mag, down_m, mag, None, imu=(t_imu + 0.05, down_i, gyro_i), mode=mode)
    err_w = wrap180(wrong.heading_deg[late] - true_heading_deg(rot_m[late]))
    assert np.sqrt(np.mean(err_w ** 2)) > 3.0


def test_px4_log_fuses_at_the_imu_rate_and_agrees_with_the_onboard_estimator():
    run, _, lines = heading_run.heading_of_file(shared("px4/sample.ulg"))
    assert run.fusion.rate_hz == pytest.approx(248.0, rel=0.05)
    assert any("ran at the IMU rate" in ln for ln in lines)
    ref = np.genfromtxt(shared("px4/sample_ulg_ref_estimator.csv"), delimiter=",", names=True)
    h_ref = np.degrees(np.interp(run.t, ref["t"], np.unwrap(np.radians(ref["heading_x_deg"]))))
    fused = wrap180(run.heading_deg - h_ref)
    static = wrap180(run.static_heading_deg - h_ref)
    # The onboard estimator uses the same magnetometer (a convention check, not truth): the fused heading
    # follows it within a degree, and closer than the per-sample compass does.
    assert abs(np.nanmean(fused)) < 1.5 and np.nanstd(fused) < 1.0
    assert np.nanstd(fused) < 0.5 * np.nanstd(static)
