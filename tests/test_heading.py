"""Known answers and properties of the tilt-compensated heading, roll and pitch."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ecompass.heading import heading_deg, horizontal_axes, horizontal_field, roll_pitch_deg
from synth import body_samples, earth_field, true_heading_deg

M_NED = earth_field(0.5, 60.0)
DOWN_FRD = np.array([0.0, 0.0, 1.0])


def field_at_heading(psi_deg):
    """Body FRD field for a level body with heading psi."""
    r = Rotation.from_euler("Z", psi_deg, degrees=True)
    return r.inv().apply(M_NED)


@pytest.mark.parametrize("psi", [0.0, 45.0, 90.0, 135.0, 180.0, 270.0, 359.0])
def test_level_heading(psi):
    assert heading_deg(DOWN_FRD, field_at_heading(psi)) == pytest.approx(psi, abs=1e-9)


def test_level_north_and_east_known_values():
    # Pointing north: field along +x and down. Pointing east: north is on the left (-y in FRD).
    assert heading_deg(DOWN_FRD, [0.25, 0.0, 0.43]) == pytest.approx(0.0)
    assert heading_deg(DOWN_FRD, [0.0, -0.25, 0.43]) == pytest.approx(90.0)
    assert heading_deg(DOWN_FRD, [0.0, 0.25, 0.43]) == pytest.approx(270.0)


def test_wrap_at_0_and_360():
    h = heading_deg(np.tile(DOWN_FRD, (4, 1)),
                    np.array([field_at_heading(a) for a in (-1e-12, 1e-9, 359.999999, 360.0)]))
    assert np.all((h >= 0.0) & (h < 360.0))
    assert h[1] == pytest.approx(1e-9, abs=1e-8)
    assert h[2] == pytest.approx(359.999999, abs=1e-6)


@pytest.mark.parametrize("bank", [90.0, -90.0])
def test_90_degree_bank_keeps_heading(bank):
    r = Rotation.from_euler("ZYX", [30.0, 0.0, bank], degrees=True)
    down, mag = body_samples(r)
    assert heading_deg(down, mag) == pytest.approx(30.0, abs=1e-9)
    roll, pitch = roll_pitch_deg(down[None], "z-down")
    assert roll[0] == pytest.approx(bank, abs=1e-9)
    assert pitch[0] == pytest.approx(0.0, abs=1e-9)


def test_pitch_sign_nose_up_positive():
    r = Rotation.from_euler("ZYX", [0.0, 20.0, 0.0], degrees=True)  # nose up 20 deg
    down, mag = body_samples(r)
    roll, pitch = roll_pitch_deg(down[None], "z-down")
    assert pitch[0] == pytest.approx(20.0)
    # The z-up body (FLU) is FRD with y and z negated: same physical roll and pitch.
    flu = down * [1, -1, -1]
    roll2, pitch2 = roll_pitch_deg(flu[None], "z-up")
    assert pitch2[0] == pytest.approx(20.0) and roll2[0] == pytest.approx(0.0, abs=1e-9)


def test_unusable_rows_are_nan():
    down = np.array([[0, 0, 1.0], [0, 0, 1.0], [np.nan, 0, 1.0], [0, 0, 1.0]])
    mag = np.array([[0, 0, 0.0], [0, 0, 0.5], [0.2, 0, 0.4], [0.2, 0.1, 0.4]])
    h = heading_deg(down, mag)
    assert np.isnan(h[:3]).all() and np.isfinite(h[3])


def test_x_axis_vertical_has_no_heading():
    # Nose straight up: +x is along -down, so its horizontal projection vanishes.
    assert np.isnan(heading_deg([-1.0, 0.0, 0.0], [0.4, 0.1, 0.2]))
    assert np.isfinite(heading_deg([-1.0, 0.0, 0.01], [0.4, 0.1, 0.2]))


def test_accel_sign_flip_mirrors_heading():
    # The classic bug: using specific force as if it were gravity mirrors the heading.
    mag = field_at_heading(40.0)
    assert heading_deg(-DOWN_FRD, mag) == pytest.approx(360.0 - 40.0)


@settings(max_examples=200, deadline=None)
@given(st.floats(-180, 180), st.floats(-80, 80), st.floats(-180, 180),
       st.floats(0.2, 0.7), st.floats(-85, 85))
def test_random_attitude_recovers_heading(yaw, pitch, roll, field, incl):
    r = Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True)
    down, mag = body_samples(r, field, incl)
    err = (heading_deg(down, mag) - true_heading_deg(Rotation.from_quat([r.as_quat()]))[0] + 180.0) % 360.0 - 180.0
    assert abs(err) < 1e-6


@settings(max_examples=100, deadline=None)
@given(st.floats(-180, 180), st.floats(-60, 60), st.floats(-60, 60))
def test_any_right_handed_frame_gives_the_same_heading(yaw, pitch, roll):
    # Express the body in another right-handed frame sharing +x (FLU): heading must not change.
    r = Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True)
    down, mag = body_samples(r)
    flip = np.diag([1.0, -1.0, -1.0])
    assert heading_deg(flip @ down, flip @ mag) == pytest.approx(heading_deg(down, mag), abs=1e-7)


@settings(max_examples=100, deadline=None)
@given(st.floats(-180, 180), st.floats(-70, 70), st.floats(-70, 70))
def test_horizontal_field_is_level_field(yaw, pitch, roll):
    r = Rotation.from_euler("ZYX", [yaw, pitch, roll], degrees=True)
    down, mag = body_samples(r)
    h = horizontal_field(down[None], mag[None])[0]
    assert np.hypot(h[0], h[1]) == pytest.approx(0.25, abs=1e-9)
    assert h[2] == pytest.approx(0.5 * np.sin(np.radians(60)), abs=1e-9)
    diff = np.degrees(np.arctan2(-h[1], h[0])) - heading_deg(down, mag)
    assert abs((diff + 180.0) % 360.0 - 180.0) < 1e-6


def test_horizontal_field_of_a_frame_given_is_the_same():
    # heading_coverage takes the frame once for the raw and the calibrated field.
    rng = np.random.default_rng(4)
    down, mag = rng.standard_normal((300, 3)), rng.standard_normal((300, 3))
    down[0] = [1.0, 0.0, 0.0]                     # +x vertical: no horizontal x
    frame = horizontal_axes(down)
    for m in (mag, 2 * mag + 0.1):
        a, b = horizontal_field(down, m), horizontal_field(down, m, frame)
        assert a.tobytes() == b.tobytes()
