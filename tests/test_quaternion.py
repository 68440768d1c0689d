"""Known answers for the quaternion convention: Hamilton, scalar first, body to earth."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass import quaternion as quat

S = np.sqrt(0.5)


def test_level_north_is_identity_in_ned():
    # Body FRD level, +x north: down = +z body, field north and down.
    q = quat.from_triad(np.array([[0, 0, 1.0]]), np.array([[0.2, 0, 0.4]]), "ned")
    np.testing.assert_allclose(q[0], [1, 0, 0, 0], atol=1e-12)
    assert quat.heading_deg(q, "ned")[0] == pytest.approx(0.0)


def test_level_north_in_enu_is_the_frame_swap():
    q = quat.from_triad(np.array([[0, 0, 1.0]]), np.array([[0.2, 0, 0.4]]), "enu")
    # v_enu = q v_body q*: body x (north) -> ENU y, body y (east) -> ENU x, body z (down) -> -z.
    np.testing.assert_allclose(quat.rotate(q[0], [1, 0, 0]), [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(quat.rotate(q[0], [0, 1, 0]), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(quat.rotate(q[0], [0, 0, 1]), [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(np.abs(q[0]), [0, S, S, 0], atol=1e-12)
    assert quat.heading_deg(q, "enu")[0] == pytest.approx(0.0)


def test_ninety_degree_bank_right_side_down():
    # FRD body rolled 90 deg right (right wing down): down is body +y; nose north.
    q = quat.from_triad(np.array([[0, 1.0, 0]]), np.array([[0.2, 0.4, 0.0]]), "ned")
    np.testing.assert_allclose(q[0], [S, S, 0, 0], atol=1e-12)   # +90 deg about +x (north)
    d = quat.down_in_body(q, "ned")
    np.testing.assert_allclose(d[0], [0, 1, 0], atol=1e-12)
    assert quat.heading_deg(q, "ned")[0] == pytest.approx(0.0)
    q_enu = quat.ned_to_enu(q)
    np.testing.assert_allclose(quat.rotate(q_enu[0], [0, 1, 0]), [0, 0, -1], atol=1e-12)


def test_facing_east_is_ninety():
    q = quat.from_triad(np.array([[0, 0, 1.0]]), np.array([[0.0, -0.2, 0.4]]), "ned")
    np.testing.assert_allclose(q[0], [S, 0, 0, S], atol=1e-12)
    assert quat.heading_deg(q, "ned")[0] == pytest.approx(90.0)
    assert quat.heading_deg(quat.ned_to_enu(q), "enu")[0] == pytest.approx(90.0)


def test_multiply_known_answer():
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_allclose(quat.multiply(i, j), k)
    np.testing.assert_allclose(quat.multiply(j, i), -k)


unit3 = st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1)


@settings(max_examples=50, deadline=None)
@given(unit3, st.floats(-np.pi, np.pi), unit3)
def test_rotate_matches_matrix_and_frames_round_trip(axis, angle, v):
    q = quat.from_axis_angle(axis, angle)
    r = quat.rotate(q[None], np.eye(3)).T            # columns: images of the body axes
    np.testing.assert_allclose(quat.from_matrix(r[None])[0] * np.sign(q[0] or 1), q, atol=1e-9)
    np.testing.assert_allclose(quat.rotate(q, v), r @ np.asarray(v), atol=1e-12)
    back = quat.ned_to_enu(quat.enu_to_ned(q))
    np.testing.assert_allclose(quat.rotate(back, v), quat.rotate(q, v), atol=1e-12)
