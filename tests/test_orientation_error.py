"""BROAD's error metric against hand-computed cases."""
import numpy as np
import pytest

from ecompass import quaternion as quat
from ecompass.orientation_error import error_angles_deg, orientation_error


def test_pure_heading_error():
    ref = quat.from_axis_angle([1, 0, 0], np.radians(30.0))[None]   # any reference
    q = quat.multiply(quat.from_axis_angle([0, 0, 1], np.radians(10.0)), ref)   # 10 deg about earth vertical
    h, i, t = error_angles_deg(q, ref)
    assert h[0] == pytest.approx(10.0) and i[0] == pytest.approx(0.0, abs=1e-6) and t[0] == pytest.approx(10.0)


def test_pure_inclination_error():
    ref = np.array([[1.0, 0, 0, 0]])
    q = quat.from_axis_angle([0, 1, 0], np.radians(4.0))[None]
    h, i, t = error_angles_deg(q, ref)
    assert h[0] == pytest.approx(0.0, abs=1e-9) and i[0] == pytest.approx(4.0) and t[0] == pytest.approx(4.0)


def test_combined_and_sign_and_wrap():
    # q_err = qz(-170 deg) ⊗ qx(3 deg): heading -170, inclination 3 (the order of BROAD's split).
    e = quat.multiply(quat.from_axis_angle([0, 0, 1], np.radians(-170.0)),
                      quat.from_axis_angle([1, 0, 0], np.radians(3.0)))
    ref = quat.from_axis_angle([0.3, -0.2, 0.9], 1.1)[None]
    q = quat.multiply(e, ref)
    h, i, t = error_angles_deg(q, ref)
    assert h[0] == pytest.approx(-170.0) and i[0] == pytest.approx(3.0)
    # total: cos(t/2) = cos(85 deg) cos(1.5 deg)
    assert t[0] == pytest.approx(np.degrees(2 * np.arccos(np.cos(np.radians(85)) * np.cos(np.radians(1.5)))))
    # -q is the same rotation
    h2, _, t2 = error_angles_deg(-q, ref)
    assert h2[0] == pytest.approx(-170.0) and t2[0] == pytest.approx(t[0])


def test_rms_over_mask_skips_nan():
    ref = np.tile([1.0, 0, 0, 0], (4, 1))
    q = quat.from_axis_angle([[0, 0, 1]] * 4, np.radians([3.0, -4.0, 50.0, 1.0]))
    q[3] = np.nan
    e = orientation_error(q, ref, np.array([True, True, False, True]))
    assert e.samples == 2
    assert e.heading_rms_deg == pytest.approx(np.sqrt((9 + 16) / 2))
    assert e.total_rms_deg == pytest.approx(np.sqrt((9 + 16) / 2))
