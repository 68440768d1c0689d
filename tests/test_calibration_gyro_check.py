"""The calibration is kept only where it makes the field agree better with the gyro."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

pytest.importorskip("vqf")

from conftest import shared  # noqa: E402
from ecompass import heading_run, pipeline  # noqa: E402
from ecompass.apply import apply_calibration  # noqa: E402
from ecompass.calibration_gyro_check import check_calibration_with_gyro, gyro_orientation  # noqa: E402
from ecompass.orientation_error import orientation_error  # noqa: E402
from synth import earth_field  # noqa: E402


def _turning(n=9000, ts=0.01, seed=0):
    t = np.arange(n) * ts
    w = np.column_stack([0.6 * np.sin(0.31 * t), 0.5 * np.sin(0.23 * t + 1), 0.8 * np.sin(0.17 * t + 2)])
    w[:500] = 0.0
    rots = [Rotation.identity()]
    for k in range(n - 1):
        rots.append(rots[-1] * Rotation.from_rotvec(w[k] * ts))
    rot = Rotation.concatenate(rots)
    rng = np.random.default_rng(seed)
    down = rot.inv().apply([0, 0, 1.0]) + rng.normal(0, 1e-3, (n, 3))
    mag = rot.inv().apply(earth_field(0.5, 60.0)) + rng.normal(0, 5e-4, (n, 3))
    return t, down, mag, w + rng.normal(0, 1e-3, (n, 3))


SOFT = np.array([[1.12, 0.06, -0.04], [0.06, 0.9, 0.05], [-0.04, 0.05, 1.05]])
OFFSET = np.array([0.2, -0.1, 0.15])


def test_a_wrong_calibration_of_a_good_field_is_not_applied():
    t, down, mag, gyro = _turning()
    q6 = gyro_orientation(t, down, gyro)
    bad = apply_calibration(mag, np.zeros(3), SOFT)        # a soft iron the sensor does not have
    ok = np.ones(len(t), bool)
    chk = check_calibration_with_gyro(t, q6, mag, bad, ok)
    (v,) = chk.spans
    assert not v.applied and v.scatter_cal_deg > 2 * v.scatter_raw_deg
    np.testing.assert_array_equal(chk.mag, mag)
    assert "NOT applied" in chk.messages[0] and "--apply-cal always" in chk.messages[0]
    kept = check_calibration_with_gyro(t, q6, mag, bad, ok, mode="always")
    np.testing.assert_array_equal(kept.mag, bad)
    assert "applied (--apply-cal always)" in kept.messages[0]


def test_the_right_calibration_of_a_distorted_field_is_applied_per_span():
    t, down, mag, gyro = _turning()
    raw = mag @ SOFT.T + OFFSET
    cal = apply_calibration(raw, OFFSET, np.linalg.inv(SOFT))
    half = t[len(t) // 2]
    # Span 1 gets the right calibration, span 2 a wrong one (the raw field there is undistorted).
    raw[t > half] = mag[t > half]
    cal[t > half] = apply_calibration(mag[t > half], np.zeros(3), SOFT)
    q6 = gyro_orientation(t, down, gyro)
    chk = check_calibration_with_gyro(t, q6, raw, cal, np.ones(len(t), bool),
                                      [(0.0, half, "segment 1"), (half + 0.01, t[-1], "segment 2")])
    assert [s.applied for s in chk.spans] == [True, False]
    assert chk.spans[0].scatter_cal_deg < 0.2 * chk.spans[0].scatter_raw_deg
    np.testing.assert_allclose(chk.mag[t <= half], cal[t <= half])
    np.testing.assert_allclose(chk.mag[t > half + 0.01], mag[t > half + 0.01])


def test_broad_01_full_model_is_not_applied_and_the_heading_is_better_for_it(tmp_path):
    """BROAD 01 (factory calibrated): the fitted soft iron turns the field with the orientation."""
    from ecompass import calfile

    base = shared("broad/01_undisturbed_slow_rotation_A.csv")[:-4]
    norm, _ = pipeline.load_for_calibration(base + ".csv")
    calfile.save(pipeline.calibrate(norm).calibration, str(tmp_path / "c.json"))
    cal = calfile.load(str(tmp_path / "c.json"))
    truth = np.loadtxt(base + "_truth.csv", delimiter=",", skiprows=1)
    ref, mv = truth[:, 4:8], truth[:, 9] > 0
    errs = {}
    for mode in ("auto", "always"):
        run, _, lines = heading_run.heading_of_file(base + ".csv", cal, "c.json", base + "_gyr.csv", earth="enu",
                                                    apply_cal=mode)
        errs[mode] = orientation_error(run.q, ref, mv).heading_rms_deg
        if mode == "auto":
            assert any("calibration on the whole recording" in ln and "NOT applied" in ln for ln in lines)
            assert any("gyro + accelerometer + magnetometer as recorded (the calibration is not applied" in ln
                       for ln in lines)
        else:
            assert any("gyro + accelerometer + calibrated magnetometer" in ln for ln in lines)
    assert errs["auto"] < errs["always"] - 0.5
