"""Time alignment: interpolation onto magnetometer times, NaN, stale and gap handling."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass.errors import UserError
from ecompass.io.align import align, stale_mask, to_recording


def test_linear_accel_is_interpolated_exactly():
    t_imu = np.arange(0.0, 1.0, 0.004)                       # 250 Hz
    accel = np.column_stack([t_imu, 2 * t_imu, -9.8 + 0 * t_imu])
    t_mag = np.arange(0.001, 0.99, 0.0103)                   # ~97 Hz, off the IMU grid
    mag = np.column_stack([np.sin(t_mag), np.cos(t_mag), 0.4 + t_mag])
    al = align(t_mag, mag, t_imu, accel)
    assert al.dropped == {"nan": 0, "stale": 0, "gap": 0, "imu_nan": 0}
    np.testing.assert_allclose(al.t, t_mag)
    np.testing.assert_allclose(al.accel[:, 0], t_mag, atol=1e-12)
    np.testing.assert_allclose(al.accel[:, 1], 2 * t_mag, atol=1e-12)
    assert al.rates_hz["accel"] == pytest.approx(250.0, rel=1e-3)


def test_nan_zero_and_stale_magnetometer_samples_are_dropped_and_counted():
    t = np.arange(10) * 0.01
    mag = np.array([[1, 2, 3], [np.nan] * 3, [1, 2, 3], [1, 2, 3.001], [0, 0, 0],
                    [1, 2, 3.001], [1, 2, 3.001], [4, 5, 6], [np.inf, 1, 1], [4, 5, 7]], float)
    accel = np.tile([0.0, 0.0, 1.0], (10, 1))
    al = align(t, mag, t, accel)
    # Row 2 repeats row 0 (the previous *kept* sample, row 1 being NaN): stale.
    # Rows 5 and 6 repeat row 3: stale. Rows 1, 4 (all zero) and 8 are not readings.
    assert al.dropped["nan"] == 3
    assert al.dropped["stale"] == 3
    np.testing.assert_allclose(al.t, t[[0, 3, 7, 9]])


def test_never_extrapolates_or_bridges_an_imu_gap():
    t_imu = np.r_[np.arange(0.0, 1.0, 0.01), np.arange(2.0, 3.0, 0.01)]   # 1 s hole
    accel = np.column_stack([t_imu, t_imu, t_imu])
    t_mag = np.array([-0.5, 0.5, 1.5, 2.5, 3.5])
    mag = np.column_stack([t_mag + 1, t_mag, t_mag])
    al = align(t_mag, mag, t_imu, accel)
    np.testing.assert_allclose(al.t, [0.5, 2.5])
    assert al.dropped["gap"] == 3


def test_imu_nan_rows_open_a_gap():
    t_imu = np.arange(0.0, 1.0, 0.01)
    accel = np.tile([0.0, 0.0, -9.8], (len(t_imu), 1))
    accel[40:60] = np.nan
    t_mag = np.array([0.305, 0.505, 0.705])
    al = align(t_mag, np.tile([0.2, 0.0, 0.4], (3, 1)) + t_mag[:, None], t_imu, accel)
    assert al.dropped["imu_nan"] == 20
    np.testing.assert_allclose(al.t, [0.305, 0.705])


def test_unsorted_streams_are_put_in_time_order():
    t_imu = np.array([0.2, 0.0, 0.1, 0.3])
    accel = np.column_stack([t_imu, t_imu, t_imu])
    t_mag = np.array([0.25, 0.05])
    mag = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    al = align(t_mag, mag, t_imu, accel)
    np.testing.assert_allclose(al.t, [0.05, 0.25])
    np.testing.assert_allclose(al.accel[:, 0], [0.05, 0.25])
    np.testing.assert_allclose(al.mag, [[0, 1.0, 0], [1.0, 0, 0]])


def test_to_recording_starts_time_at_zero_and_fills_info():
    t = 100.0 + np.arange(20) * 0.01
    mag = np.column_stack([np.arange(20.0), np.ones(20), np.ones(20)])
    al = align(t, mag, t, np.tile([0, 0, 1.0], (20, 1)))
    rec = to_recording("x.log", "test", al, {"mag_units": "gauss"}, {"notes": ["n"]})
    assert rec.t[0] == 0.0 and rec.info["t0_s"] == pytest.approx(100.0)
    assert rec.info["duration_s"] == pytest.approx(0.19)
    assert rec.info["rows"] == 20 and rec.info["dropped"]["stale"] == 0
    assert rec.conventions == {"mag_units": "gauss"} and rec.info["notes"] == ["n"]


def test_too_few_samples_is_a_one_line_user_error_naming_the_file():
    t = np.arange(5) * 0.01
    al = align(t, np.column_stack([t + 1, t, t]), t, np.tile([0, 0, 1.0], (5, 1)))
    with pytest.raises(UserError, match=r"^short\.log: only 5 magnetometer samples"):
        to_recording("short.log", "test", al, {}, {})


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=20, max_value=300), st.floats(min_value=1.2, max_value=6.0),
       st.floats(min_value=0.0, max_value=1.0), st.integers(min_value=0, max_value=2 ** 31))
def test_property_output_is_inside_the_imu_span_and_counts_add_up(n_imu, ratio, frac_bad, seed):
    rng = np.random.default_rng(seed)
    t_imu = np.cumsum(rng.uniform(0.002, 0.006, n_imu))
    accel = rng.normal(size=(n_imu, 3))
    n_mag = max(2, int(n_imu / ratio))
    t_mag = np.sort(rng.uniform(t_imu[0] - 0.05, t_imu[-1] + 0.05, n_mag))
    mag = rng.normal(size=(n_mag, 3))
    bad = rng.random(n_mag) < frac_bad * 0.5
    mag[bad] = np.nan
    rep = np.nonzero(rng.random(n_mag) < 0.2)[0]
    rep = rep[rep > 0]
    mag[rep] = mag[rep - 1]
    al = align(t_mag, mag, t_imu, accel)
    d = al.dropped
    assert len(al.t) + d["nan"] + d["stale"] + d["gap"] == n_mag
    assert np.all(al.t >= t_imu[0]) and np.all(al.t <= t_imu[-1])
    assert np.all(np.isfinite(al.mag)) and np.all(np.isfinite(al.accel))
    assert not np.any(stale_mask(al.mag))
    # Interpolated values lie between the neighbouring IMU samples.
    k = np.searchsorted(t_imu, al.t, side="right") - 1
    k1 = np.minimum(k + 1, n_imu - 1)
    lo = np.minimum(accel[k], accel[k1]) - 1e-12
    hi = np.maximum(accel[k], accel[k1]) + 1e-12
    assert np.all((al.accel >= lo) & (al.accel <= hi))
