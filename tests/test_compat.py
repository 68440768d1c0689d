"""Tests for ecompass.compat, the application note's 2-D method."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass import compat
from ecompass.compat import (
    Result,
    apply_hard_iron_correction,
    apply_soft_iron_correction,
    calc_bank_elevation,
    calc_heading,
    id_hard_iron_correction,
    id_soft_iron_correction,
    mag_cal,
)
from ecompass.errors import UserError
from ecompass.fit.planar import rot2
from ecompass.heading import heading_deg, roll_pitch_deg

BH, BV = 0.25, 0.43  # horizontal and vertical (down) Earth field, Gauss


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def body(heading, elevation, bank, field=(BH, 0.0, BV)):
    """Gravity-convention accel and field in body axes for a ZYX attitude (NED)."""
    r = rz(heading) @ ry(elevation) @ rx(bank)  # body -> NED
    return r.T @ np.array([0.0, 0.0, 1.0]), r.T @ np.asarray(field, float)


def angdiff(a, b):
    return np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b))))


def level_heading(mx, my, mz=BV, heading_gt180=True):
    mx, my = np.atleast_1d(mx).astype(float), np.atleast_1d(my).astype(float)
    z = np.zeros_like(mx)
    return calc_heading(z, z, mx, my, np.full_like(mx, mz), heading_gt180)


def ellipse(a, b, theta, n=3600, centre=(0.0, 0.0)):
    """Dense ellipse with semi-axes a (major, at angle theta) and b; t = 0 on the major axis."""
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    xy = rot2(theta) @ np.vstack([a * np.cos(t), b * np.sin(t)])
    return xy[0] + centre[0], xy[1] + centre[1]


# ------------------------------------------------------------------ Result


def test_result_reads_as_attributes_and_mapping():
    r = calc_bank_elevation([0.0], [0.0], [1.0])
    assert isinstance(r, Result)
    assert r.bank is r["bank"] and r.elevation is r["elevation"]
    assert set(r.keys()) == {"bank", "elevation"}
    assert set(dict(r)) == {"bank", "elevation"}
    with pytest.raises(AttributeError):
        r.nope
    with pytest.raises(KeyError):
        r["nope"]


# ------------------------------------------------------------------ level known answers


@pytest.mark.parametrize("deg, mx, my", [
    (0.0, BH, 0.0),           # x points north
    (90.0, 0.0, -BH),         # x points east: north is to the left (-y)
    (180.0, -BH, 0.0),        # south
    (270.0, 0.0, BH),         # west
    (45.0, BH, -BH),
])
def test_level_heading_known_answers(deg, mx, my):
    r = level_heading(mx, my)
    assert r.heading[0] == pytest.approx(math.radians(deg), abs=1e-12)
    # level: tilt compensation changes nothing
    assert r.mx[0] == pytest.approx(mx) and r.my[0] == pytest.approx(my)


def test_level_heading_matches_generated_attitude():
    for deg in (0, 30, 90, 150, 200, 300):
        a, m = body(math.radians(deg), 0.0, 0.0)
        be = calc_bank_elevation(*a)
        r = calc_heading(be.bank, be.elevation, *m)
        assert float(r.heading) == pytest.approx(math.radians(deg), abs=1e-12)


def test_heading_wrap_0_360():
    # a hair west of north wraps to just below 2*pi, never to 2*pi itself
    r = level_heading([BH, BH, BH, BH], [1e-3, 1e-300, -0.0, 0.0])
    h = r.heading
    assert np.all(h >= 0) and np.all(h < 2 * np.pi)
    assert h[0] == pytest.approx(2 * np.pi - math.atan2(1e-3, BH))
    assert h[1] < 2 * np.pi and h[2] == 0.0 and h[3] == 0.0


def test_heading_range_pm_pi():
    mx = np.array([BH, 0.0, 0.0, -BH, -BH, -BH])
    my = np.array([0.0, -BH, BH, 0.0, -0.0, 1e-3])
    h = level_heading(mx, my, heading_gt180=False).heading
    assert np.all(h > -np.pi) and np.all(h <= np.pi)
    # north 0, east +pi/2, west -pi/2, south +pi whatever the sign of zero
    np.testing.assert_allclose(h[:5], [0.0, np.pi / 2, -np.pi / 2, np.pi, np.pi], atol=1e-15)
    assert h[5] == pytest.approx(-np.pi + math.atan2(1e-3, BH))
    # the same data in [0, 2*pi)
    h2 = level_heading(mx, my, heading_gt180=True).heading
    np.testing.assert_allclose(np.mod(h, 2 * np.pi), h2, atol=1e-15)
    assert h2[2] == pytest.approx(1.5 * np.pi)


def test_wrap_heading_edges():
    h = compat.wrap_heading(np.array([-np.pi, np.pi, 3 * np.pi, -1e-20, 2 * np.pi]), False)
    np.testing.assert_allclose(h, [np.pi, np.pi, np.pi, -1e-20, 0.0], atol=1e-15)
    h = compat.wrap_heading(np.array([-1e-20, 2 * np.pi, -np.pi / 2]), True)
    assert np.all(h < 2 * np.pi)
    np.testing.assert_allclose(h, [0.0, 0.0, 1.5 * np.pi], atol=1e-15)


# ------------------------------------------------------------------ bank and elevation


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_bank_plus_minus_90(sign):
    # bank +90: right side (+y) down, gravity along +y
    a, m = body(0.0, 0.0, sign * np.pi / 2)
    np.testing.assert_allclose(a, [0.0, sign, 0.0], atol=1e-15)
    np.testing.assert_allclose(m, [BH, sign * BV, 0.0], atol=1e-15)
    be = calc_bank_elevation(*a)
    assert float(be.bank) == pytest.approx(sign * np.pi / 2)
    assert float(be.elevation) == pytest.approx(0.0, abs=1e-15)
    r = calc_heading(be.bank, be.elevation, *m)
    assert float(r.mx) == pytest.approx(BH) and float(r.my) == pytest.approx(0.0, abs=1e-15)
    assert float(angdiff(r.heading, 0.0)) == pytest.approx(0.0, abs=1e-12)
    # and heading east while banked
    a, m = body(np.pi / 2, 0.0, sign * np.pi / 2)
    be = calc_bank_elevation(*a)
    r = calc_heading(be.bank, be.elevation, *m)
    assert float(r.heading) == pytest.approx(np.pi / 2, abs=1e-12)


def test_elevation_sign_nose_up_positive():
    # nose up 30 deg: x axis above the horizon, gravity gets a -x component
    a, _ = body(0.0, math.radians(30.0), 0.0)
    assert a[0] == pytest.approx(-0.5)
    be = calc_bank_elevation(*a)
    assert float(be.elevation) == pytest.approx(math.radians(30.0))
    # nose down (the note's Figure 2): a negative rotation, a negative elevation
    be = calc_bank_elevation(0.5, 0.0, math.sqrt(0.75))
    assert float(be.elevation) == pytest.approx(-math.radians(30.0))
    assert float(be.bank) == pytest.approx(0.0)
    # same sign as ecompass.heading's pitch
    roll, pitch = roll_pitch_deg(np.array([[0.5, 0.2, 0.8]]))
    be = calc_bank_elevation(0.5, 0.2, 0.8)
    assert math.degrees(float(be.elevation)) == pytest.approx(pitch[0])
    assert math.degrees(float(be.bank)) == pytest.approx(roll[0])


def test_bank_elevation_scale_invariant_and_shape():
    ax, ay, az = np.array([0.1, -0.3]), np.array([0.2, 0.5]), np.array([0.9, 0.7])
    a = calc_bank_elevation(ax, ay, az)
    b = calc_bank_elevation(9.81 * ax, 9.81 * ay, 9.81 * az)
    np.testing.assert_allclose(a.bank, b.bank)
    np.testing.assert_allclose(a.elevation, b.elevation)
    assert a.bank.shape == (2,)
    with pytest.raises(UserError):
        calc_bank_elevation([0.0, 1.0], [0.0], [1.0])


def test_calc_heading_removes_tilt():
    # 50 deg of elevation (the note's Figures 3-5) leaves the heading unchanged once compensated
    for hdg in np.radians([10.0, 100.0, 250.0]):
        a, m = body(hdg, math.radians(50.0), math.radians(-20.0))
        be = calc_bank_elevation(*a)
        r = calc_heading(be.bank, be.elevation, *m)
        assert float(r.heading) == pytest.approx(hdg, abs=1e-12)
        assert float(r.mx) == pytest.approx(BH * math.cos(hdg))
        assert float(r.my) == pytest.approx(-BH * math.sin(hdg))
        # the uncompensated heading is wrong
        assert abs(float(angdiff(math.atan2(-m[1], m[0]), hdg))) > math.radians(1.0)


@settings(max_examples=300, deadline=None)
@given(
    hdg=st.floats(-np.pi, np.pi),
    elev=st.floats(math.radians(-85.0), math.radians(85.0)),
    bank=st.floats(-np.pi, np.pi),
    incl=st.floats(math.radians(-80.0), math.radians(80.0)),
    g=st.floats(0.2, 20.0),
    f=st.floats(0.05, 2.0),
)
def test_calc_heading_agrees_with_cross_product_form(hdg, elev, bank, incl, g, f):
    field = f * np.array([math.cos(incl), 0.0, math.sin(incl)])
    a, m = body(hdg, elev, bank, field)
    a = g * a  # gravity convention: accel along down, any scale
    be = calc_bank_elevation(*a)
    r = calc_heading(be.bank, be.elevation, *m)
    ref = math.radians(float(heading_deg(a, m)))
    assert abs(float(angdiff(r.heading, ref))) < 1e-7
    assert abs(float(angdiff(r.heading, hdg))) < 1e-7
    assert 0.0 <= float(r.heading) < 2 * np.pi


# ------------------------------------------------------------------ hard iron


def test_id_hard_iron_recovers_offset_exactly():
    x, y = ellipse(0.3, 0.2, 0.4, centre=(0.12, -0.07))
    hi = id_hard_iron_correction(x, y)
    assert set(hi) == {"x_offset", "y_offset"}
    assert hi.x_offset == pytest.approx(0.12, abs=1e-6)
    assert hi.y_offset == pytest.approx(-0.07, abs=1e-6)
    # axis-aligned circle: extremes are samples, so the mid-range is exact
    x, y = ellipse(BH, BH, 0.0, n=360, centre=(0.2, 0.05))
    hi = id_hard_iron_correction(x, y)
    assert hi.x_offset == pytest.approx(0.2, abs=1e-14)
    assert hi.y_offset == pytest.approx(0.05, abs=1e-14)


def test_id_hard_iron_is_max_plus_min_over_two():
    x = np.array([1.0, 3.0, -2.0, 0.5])
    y = np.array([0.0, -4.0, 2.0, 1.0])
    hi = id_hard_iron_correction(x, y)
    assert (hi.x_offset, hi.y_offset) == (0.5, -1.0)


def test_apply_hard_iron_centres_and_gives_heading():
    hdg = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    x, y = BH * np.cos(hdg) + 0.1, -BH * np.sin(hdg) - 0.2
    hi = id_hard_iron_correction(x, y)
    r = apply_hard_iron_correction(x, y, hi.x_offset, hi.y_offset)
    np.testing.assert_allclose(np.hypot(r.mx, r.my), BH, atol=1e-12)
    np.testing.assert_allclose(angdiff(r.heading, hdg), 0.0, atol=1e-12)
    r2 = apply_hard_iron_correction(x, y, hi.x_offset, hi.y_offset, heading_gt180=False)
    assert np.all(r2.heading <= np.pi) and np.min(r2.heading) < 0


# ------------------------------------------------------------------ soft iron


@pytest.mark.parametrize("theta", [0.0, 0.4, -0.9, 1.3])
def test_id_soft_iron_recovers_theta_and_scale_exactly(theta):
    x, y = ellipse(0.3, 0.2, theta)
    si = id_soft_iron_correction(x, y)
    assert set(si) == {"theta", "scale_factor"}
    assert si.theta == pytest.approx(theta, abs=1e-12)
    assert si.scale_factor == pytest.approx(1.5, abs=1e-12)


@pytest.mark.parametrize("theta", [0.4, -0.4, np.pi / 2])
def test_id_soft_iron_theta_is_an_axis(theta):
    # the only largest-radius sample is at the far end of the major axis (t = pi)
    x, y = ellipse(0.3, 0.2, theta)
    x[0] *= 0.99
    y[0] *= 0.99
    k = int(np.argmax(np.hypot(x, y)))
    assert abs(abs(math.atan2(y[k], x[k]) - theta) - np.pi) < 1e-9
    si = id_soft_iron_correction(x, y)
    assert si.theta == pytest.approx(theta, abs=1e-12)
    assert -np.pi / 2 < si.theta <= np.pi / 2


def test_id_soft_iron_minor_axis_is_smallest_radius_sample():
    # sparse samples: largest radius 2 at 30 deg, smallest 0.8 at an angle that is
    # not perpendicular to it, plus others in between
    ang = np.radians([30.0, 75.0, 150.0, 200.0])
    rad = np.array([2.0, 1.5, 0.8, 1.9])
    x, y = rad * np.cos(ang), rad * np.sin(ang)
    si = id_soft_iron_correction(x, y)
    assert si.theta == pytest.approx(math.radians(30.0))
    assert si.scale_factor == pytest.approx(2.0 / 0.8)


def test_apply_soft_iron_makes_a_circle():
    theta = 0.7
    x, y = ellipse(0.3, 0.2, theta)
    r = apply_soft_iron_correction(x, y, theta, 1.5)
    # the major axis shrinks onto the minor: a circle of the minor radius
    np.testing.assert_allclose(np.hypot(r.mx, r.my), 0.2, atol=1e-12)
    # the minor axis is untouched
    k = len(x) // 4  # t = pi/2, on the minor axis
    assert (r.mx[k], r.my[k]) == pytest.approx((x[k], y[k]), abs=1e-12)
    np.testing.assert_allclose(r.heading, np.mod(np.arctan2(-r.my, r.mx), 2 * np.pi))
    # theta + pi is the same axis and the same correction
    r2 = apply_soft_iron_correction(x, y, theta + np.pi, 1.5)
    np.testing.assert_allclose(r2.mx, r.mx, atol=1e-12)
    with pytest.raises(UserError):
        apply_soft_iron_correction(x, y, theta, 0.0)


def test_soft_iron_pipeline_recovers_heading():
    hdg = np.linspace(0, 2 * np.pi, 3600, endpoint=False)
    s = rot2(0.3) @ np.diag([1.4, 1.0]) @ rot2(-0.3)
    xy = s @ np.vstack([BH * np.cos(hdg), -BH * np.sin(hdg)])
    si = id_soft_iron_correction(*xy)
    r = apply_soft_iron_correction(xy[0], xy[1], si.theta, si.scale_factor)
    assert si.scale_factor == pytest.approx(1.4, rel=1e-5)
    assert np.max(np.abs(angdiff(r.heading, hdg))) < math.radians(0.05)


def test_id_soft_iron_rejects_zero_radius():
    with pytest.raises(UserError):
        id_soft_iron_correction([0.0, 1.0, -1.0], [0.0, 0.5, 0.2])


# ------------------------------------------------------------------ mag_cal


def synthetic(n, hdg0=0.0, hard=(0.08, -0.05, 0.02), theta=0.5, k=1.3, rng=None, noise=0.0,
              elev=0.0, bank=0.0):
    """Level (or fixed-tilt) turns with horizontal hard and soft iron, N x 6 (g, Gauss)."""
    hdg = (hdg0 + np.linspace(0, 2 * np.pi, n, endpoint=False)) % (2 * np.pi)
    s = np.eye(3)
    s[:2, :2] = rot2(theta) @ np.diag([k, 1.0]) @ rot2(-theta)
    rows = []
    for h in hdg:
        a, m = body(h, elev, bank)
        m = s @ m + np.asarray(hard)
        rows.append(np.concatenate([a, m]))
    d = np.array(rows)
    if noise and rng is not None:
        d[:, 3:] += rng.normal(0.0, noise, (n, 3))
    return d, hdg


def test_mag_cal_recovers_level_heading():
    cal, _ = synthetic(1440)
    sens, hdg = synthetic(500, hdg0=0.123)
    raw = np.arctan2(-sens[:, 4], sens[:, 3])
    assert np.max(np.abs(angdiff(raw, hdg))) > math.radians(10.0)  # distortion matters
    r = mag_cal(cal, sens)
    assert {"mx", "my", "heading"} <= set(r)
    assert r.heading.shape == (500,)
    assert np.max(np.abs(angdiff(r.heading, hdg))) < math.radians(0.5)
    assert r.x_offset == pytest.approx(0.08, abs=1e-4)
    assert r.y_offset == pytest.approx(-0.05, abs=1e-4)
    assert r.theta == pytest.approx(0.5, abs=0.01)
    assert r.scale_factor == pytest.approx(1.3, abs=1e-3)
    np.testing.assert_allclose(np.hypot(r.mx, r.my), BH, rtol=2e-3)
    assert np.all((r.heading >= 0) & (r.heading < 2 * np.pi))


def test_mag_cal_with_noise_and_range():
    rng = np.random.default_rng(1)
    cal, _ = synthetic(2000, rng=rng, noise=2e-4)
    sens, hdg = synthetic(300, hdg0=0.4, rng=rng, noise=2e-4)
    r = mag_cal(cal, sens, heading_gt180=False)
    assert np.sqrt(np.mean(angdiff(r.heading, hdg) ** 2)) < math.radians(0.5)
    assert np.all((r.heading > -np.pi) & (r.heading <= np.pi))


def test_mag_cal_compensates_tilt_of_sensor_data():
    # an undistorted device calibrated level, then used tilted: tilt compensation alone
    # must give the exact heading (the hard and soft iron found are null)
    cal, _ = synthetic(1440, hard=(0.0, 0.0, 0.0), k=1.0)
    sens, hdg = synthetic(200, hard=(0.0, 0.0, 0.0), k=1.0, elev=math.radians(20.0),
                          bank=math.radians(-15.0))
    r = mag_cal(cal, sens)
    assert abs(r.x_offset) < 1e-12 and abs(r.y_offset) < 1e-12
    assert r.scale_factor == pytest.approx(1.0)
    assert np.max(np.abs(angdiff(r.heading, hdg))) < 1e-9
    raw = np.arctan2(-sens[:, 4], sens[:, 3])
    assert np.max(np.abs(angdiff(raw, hdg))) > math.radians(5.0)


@pytest.mark.parametrize("cal, msg", [
    (np.zeros((20, 5)), "N x 6"),
    (np.zeros(6), "N x 6"),
    (np.ones((3, 6)), "rows"),
    ("not numbers", "numeric"),
])
def test_mag_cal_rejects_bad_cal_data(cal, msg):
    sens, _ = synthetic(10)
    with pytest.raises(UserError, match=msg) as exc:
        mag_cal(cal, sens)
    assert "\n" not in str(exc.value)


def test_mag_cal_rejects_bad_sens_and_nan():
    cal, _ = synthetic(100)
    with pytest.raises(UserError, match="sens_data"):
        mag_cal(cal, np.zeros((0, 6)))
    with pytest.raises(UserError, match="sens_data"):
        mag_cal(cal, np.zeros((4, 7)))
    bad = cal.copy()
    bad[5, 4] = np.nan
    with pytest.raises(UserError, match="NaN"):
        mag_cal(bad, cal)
    # NaN in the sensor data only spoils those rows
    sens = cal[:5].copy()
    sens[2, 3] = np.nan
    h = mag_cal(cal, sens).heading
    assert np.isnan(h[2]) and np.isfinite(np.delete(h, 2)).all()


# ------------------------------------------------------------------ plots


def _pngs(d):
    files = sorted(d.glob("*.png"))
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return files


def test_mag_cal_writes_at_least_11_figures(tmp_path):
    pytest.importorskip("matplotlib")
    cal, _ = synthetic(360)
    sens, hdg = synthetic(90, hdg0=0.2)
    r = mag_cal(cal, sens, do_plot=True, plot_dir=tmp_path / "figs")
    files = _pngs(tmp_path / "figs")
    assert len(files) >= 11
    assert sorted(r.figures) == [str(f) for f in files]
    # plotting does not change the answer
    r0 = mag_cal(cal, sens)
    np.testing.assert_array_equal(r0.heading, r.heading)


def test_write_note_figures_and_single_function_plots(tmp_path):
    pytest.importorskip("matplotlib")
    from ecompass.plots import write_note_figures

    cal, _ = synthetic(360)
    files = write_note_figures(cal, cal[:50], tmp_path / "a")
    assert len(files) >= 11 and len(_pngs(tmp_path / "a")) == len(files)
    x, y = ellipse(0.3, 0.2, 0.4, n=200)
    r = apply_soft_iron_correction(x, y, 0.4, 1.5, do_plot=True, plot_dir=tmp_path / "b")
    assert len(r.figures) == 1 and len(_pngs(tmp_path / "b")) == 1
    si = id_soft_iron_correction(x, y, do_plot=True, plot_dir=tmp_path / "c")
    assert len(si.figures) == 2 and si.theta == pytest.approx(0.4)


def test_plots_default_to_directory_without_display(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    x, y = ellipse(0.3, 0.2, 0.4, n=100)
    r = apply_hard_iron_correction(x, y, 0.0, 0.0, do_plot=True)
    assert len(r.figures) == 1
    assert len(_pngs(tmp_path / "ecompass-plots")) == 1
