"""The heading stage's faster forms compute the bits of the plain numpy expressions they replace.

The gyro conventions, the calibration's gyro check and the fusion's input
cleaning were made cheaper (``bench/fusion.py`` measures them against VQF);
their decisions (the gyro time offset, which span keeps its calibration, the
rows given to VQF) must not move. Each faster form is checked here against
the expression it stands for, written out plainly.
"""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ecompass import gyro_conventions as gc
from ecompass import quaternion as quat
from ecompass.calibration_gyro_check import _block_mean, _identity, _rms, azimuth_residual_deg, horizontal_rows
from ecompass.rows import row_finite

from conftest import shared

ANY = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=150, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 40), st.integers(0, 5)), elements=ANY))
def test_row_finite_is_all_isfinite(v):
    assert np.array_equal(row_finite(v), np.all(np.isfinite(v), axis=1))


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 12), st.integers(1, 30), st.integers(0, 2 ** 32 - 1))
def test_block_mean_has_the_bits_of_the_reshaped_mean(k, m, seed):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((m * k + int(rng.integers(0, k)), 3)) * 10.0 ** rng.uniform(-8, 8, (1, 3))
    ref = x[:m * k].reshape(m, k, 3).mean(axis=1)
    got = _block_mean(x, k, m)
    assert got.shape == ref.shape and np.array_equal(got.view(np.int64), ref.view(np.int64))


def test_identity_test_is_allclose():
    rng = np.random.default_rng(3)
    raw = rng.standard_normal((5000, 3))
    rows = np.arange(5000)[:, None]
    insides = (np.ones(5000, bool), rows[:, 0] > 4500, rows[:, 0] % 7 == 0, np.zeros(5000, bool))
    for cal in (raw.copy(), raw + 1e-13, raw * 1.01, np.where(rows == 4600, raw + 1e-6, raw),
                np.where(rows == 30, raw + 1e-6, raw)):
        for inside in insides:
            assert _identity(cal, raw, inside) == np.allclose(cal[inside], raw[inside], rtol=0, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, st.integers(0, 60), elements=ANY), st.integers(0, 2 ** 32 - 1))
def test_rms_of_the_rows_inside_is_the_two_step_selection(x, seed):
    inside = np.random.default_rng(seed).random(len(x)) > 0.3
    sel = x[inside]
    sel = sel[np.isfinite(sel)]
    want = float(np.sqrt(np.mean(sel ** 2))) if sel.size else float("nan")
    got = _rms(x, inside)
    assert got == want or (np.isnan(got) and np.isnan(want))


@settings(max_examples=100, deadline=None)
@given(arrays(np.float64, st.integers(0, 50), elements=ANY))
def test_median_step_and_finite_or_zero_are_the_numpy_forms(t):
    with np.errstate(all="ignore"):
        want = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        got = gc.median_step(t)
    assert np.array_equal(np.array(got), np.array(want), equal_nan=True)
    g = np.stack([t, t[::-1], np.zeros_like(t)], axis=1)
    assert np.array_equal(gc._finite_or_zero(g), np.nan_to_num(g))


QUATS = arrays(np.float64, st.tuples(st.integers(0, 40), st.just(4)),
               elements=st.one_of(st.floats(-2, 2, width=64), ANY, st.sampled_from([0.0, -0.0, 1e-300, 1e300])))


@settings(max_examples=150, deadline=None)
@given(QUATS)
def test_quaternion_kernels_give_the_numpy_bits(q):
    """normalise, to_earth and the rotation matrices through the C kernels are the numpy code's bits."""
    from ecompass import compiled
    from ecompass import quaternion as quat

    if compiled.kernel("ecompass_quat_normalise") is None:
        pytest.skip("the compiled kernels are not built")
    with np.errstate(all="ignore"):
        got = (quat.normalise(q), quat.to_earth(q, "ned"), quat.to_earth(q, "enu"), quat.matrices(q))
        saved = compiled._lib
        compiled._lib = None
        try:
            want = (quat.normalise(q), quat.to_earth(q, "ned"), quat.to_earth(q, "enu"), quat.matrices(q))
        finally:
            compiled._lib = saved
    for a, b in zip(got, want):
        assert a.shape == b.shape
        # NaN's sign and payload aside (numpy's own steps do not fix them either), every bit is equal.
        assert np.array_equal(np.isnan(a), np.isnan(b))
        ok = ~np.isnan(a)
        assert np.array_equal(a[ok].view(np.int64), b[ok].view(np.int64))


def test_azimuth_residual_with_shared_rows_is_the_same():
    rng = np.random.default_rng(5)
    q = rng.standard_normal((3000, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    m = rng.standard_normal((3000, 3))
    valid = rng.random(3000) > 0.1
    a = azimuth_residual_deg(q, m, valid, 101)
    b = azimuth_residual_deg(q, m, valid, 101, horizontal_rows(q))
    assert np.array_equal(a, b, equal_nan=True)


def lag_search_by_definition(t, down, mag, gyro_rad_s, max_offset_s=gc.MAX_OFFSET_S):
    """The gyro time offset as first written: each lag's windows from the cumulative sum, masked."""
    ts = float(np.median(np.diff(t)))
    h = max(1, int(round(0.5 * gc.OFFSET_WINDOW_S / ts)))
    n = len(t)
    c = np.arange(h, n - h)
    c = c[::max(1, len(c) // gc.MAX_OFFSET_WINDOWS)]
    static = gc._StaticOrientation(down, mag)
    r_lo, ok_lo = static.at(c - h)
    r_hi, ok_hi = static.at(c + h)
    good = ok_lo & ok_hi
    c, r_lo, r_hi = c[good], r_lo[good], r_hi[good]
    w_obs = gc._rotvec(np.einsum("mji,mjk->mik", r_lo, r_hi)) / (t[c + h] - t[c - h])[:, None]
    sel = np.linalg.norm(w_obs, axis=1) > np.radians(5.0)
    if sel.sum() < gc.MIN_OFFSET_WINDOWS:
        return None
    c, w_obs = c[sel], w_obs[sel]
    cum = np.concatenate([np.zeros((1, 3)), np.cumsum(np.nan_to_num(gyro_rad_s), axis=0)])
    kmax = int(round(max_offset_s / ts))

    def cost(L):
        lo, hi = c - h + L, c + h + 1 + L
        inside = (lo >= 0) & (hi <= n)
        if abs(L) > kmax or inside.sum() < 0.5 * len(c):
            return np.inf
        mean_g = (cum[hi[inside]] - cum[lo[inside]]) / (2 * h + 1)
        return float(np.mean(np.sum((mean_g - w_obs[inside]) ** 2, axis=1)))

    step = max(1, h // 4)
    best = min(range(-kmax, kmax + 1, step), key=cost)
    best = min(range(best - step, best + step + 1), key=cost)
    if not np.isfinite(cost(best)):
        return None
    lo, mid, hi = cost(best - 1), cost(best), cost(best + 1)
    frac = 0.0
    if np.isfinite(lo) and np.isfinite(hi):
        den = lo - 2 * mid + hi
        frac = 0.5 * (lo - hi) / den if den > 0 else 0.0
    return float((best + frac) * ts)


@pytest.mark.parametrize("shift_s,max_offset_s", [(0.0, gc.MAX_OFFSET_S), (0.06, gc.MAX_OFFSET_S),
                                                  (-0.03, 2.0)])
def test_offset_search_is_the_definitions_on_broad(shift_s, max_offset_s):
    # A search range of 2 s puts most lags' windows partly outside the 10 s piece: the edge case.
    tab = np.loadtxt(shared("broad/01_undisturbed_slow_rotation_A.csv"), delimiter=",", skiprows=1)[6000:9000]
    gyr = np.loadtxt(shared("broad/01_undisturbed_slow_rotation_A_gyr.csv"), delimiter=",", skiprows=1)[6000:9000, 1:]
    t, down, mag = tab[:, 0], -tab[:, 1:4], tab[:, 4:7]
    g = gc.shift(t, gyr, -shift_s)
    ref = lag_search_by_definition(t, down, mag, g, max_offset_s)
    assert ref is not None
    assert gc.estimate_offset(t, down, mag, g, max_offset_s) == ref
    assert gc.estimate_offset(t, down, mag, g, max_offset_s, static=gc._StaticOrientation(down, mag)) == ref


def azimuth_residual_by_definition(q6, mag, valid, window):
    from scipy.ndimage import uniform_filter1d

    m = np.where(valid[:, None], mag, 0.0)
    w, a, b, c = q6[:, 0], q6[:, 1], q6[:, 2], q6[:, 3]
    ex = (1 - 2 * (b * b + c * c)) * m[:, 0] + 2 * (a * b - w * c) * m[:, 1] + 2 * (a * c + w * b) * m[:, 2]
    ey = 2 * (a * b + w * c) * m[:, 0] + (1 - 2 * (a * a + c * c)) * m[:, 1] + 2 * (b * c - w * a) * m[:, 2]
    h = np.hypot(ex, ey)
    ok = valid & (h > 0) & np.isfinite(h)
    with np.errstate(invalid="ignore", divide="ignore"):
        cx, cy = np.where(ok, ex / h, 0.0), np.where(ok, ey / h, 0.0)
    mx, my = uniform_filter1d(cx, window, mode="nearest"), uniform_filter1d(cy, window, mode="nearest")
    r = np.degrees(np.arctan2(cy * mx - cx * my, cx * mx + cy * my))
    return np.where(ok & ((mx != 0) | (my != 0)), r, np.nan)


@pytest.mark.parametrize("n", [0, 1, 8191, 8192, 20001])
def test_blocked_row_steps_are_the_whole_arrays(n):
    from ecompass import quaternion as quat
    from ecompass.fusion import _attitude, dip_deg
    from ecompass.heading import roll_pitch_deg

    rng = np.random.default_rng(n)
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    m = rng.standard_normal((n, 3))
    m[::97] = np.nan
    valid = np.all(np.isfinite(m), axis=1) & (rng.random(n) > 0.05)
    assert np.array_equal(azimuth_residual_deg(q, m, valid, 301), azimuth_residual_by_definition(q, m, valid, 301),
                          equal_nan=True)
    for earth, frame in (("ned", "z-down"), ("enu", "z-up")):
        qe = quat.to_earth(q, earth)
        d = quat.down_in_body(qe, earth)
        ref = (qe, *roll_pitch_deg(d, frame), quat.heading_deg(qe, earth), np.sqrt(np.einsum("ij,ij->i", m, m)),
               dip_deg(d, m))
        for got, want in zip(_attitude(q, m, earth, frame), ref):
            assert got.shape == want.shape and np.array_equal(got, want, equal_nan=True)
            assert np.array_equal(np.signbit(got), np.signbit(want))


def test_clean_zeroes_bad_rows_and_leaves_the_input_alone():
    from ecompass.fusion import _clean

    x = np.arange(12.0).reshape(4, 3)
    assert _clean(x) is x                       # nothing to clean: no copy
    y = x.copy()
    y[1, 2], y[3, 0] = np.nan, -np.inf
    before = y.copy()
    got = _clean(y)
    assert np.array_equal(y, before, equal_nan=True)
    assert np.array_equal(got, np.where(np.all(np.isfinite(y), axis=1)[:, None], y, 0.0))
    assert got.flags.c_contiguous and _clean(x[:, ::-1]).flags.c_contiguous


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 3000), st.integers(1, 400), st.integers(0, 2 ** 32 - 1))
def test_compiled_azimuth_residual_is_the_numpy_steps(n, window, seed):
    """The azimuth residual through its two C passes gives the numpy blocks' numbers, NaN at the same rows."""
    from ecompass import compiled

    if compiled.kernel("ecompass_azimuth_directions") is None:
        pytest.skip("the compiled kernels are not built")
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[rng.random(n) < 0.03] = np.nan
    m = rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-3, 3)
    m[rng.random(n) < 0.05] = np.nan
    m[rng.random(n) < 0.05] = 0.0
    m[rng.random(n) < 0.02, 1] = np.inf
    valid = rng.random(n) > 0.1
    with np.errstate(all="ignore"):
        got = azimuth_residual_deg(q, m, valid, window)
        saved = compiled._lib
        compiled._lib = None
        try:
            want = azimuth_residual_deg(q, m, valid, window)
        finally:
            compiled._lib = saved
    assert np.array_equal(np.isnan(got), np.isnan(want))
    ok = ~np.isnan(got)
    assert np.array_equal(got[ok].view(np.int64), want[ok].view(np.int64))


def _numpy_too(f):
    """``f()`` through the compiled kernels, then with them switched off (the numpy code)."""
    from ecompass import compiled

    with np.errstate(all="ignore"):
        got = f()
        saved = compiled._lib
        compiled._lib = None
        try:
            want = f()
        finally:
            compiled._lib = saved
    return got, want


def _same_bits(a, b):
    """Equal shape, NaN at the same places and every other bit equal (signs of zero included)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype
    if a.dtype.kind != "f":
        assert np.array_equal(a, b)
        return
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(a)
    assert np.array_equal(a[ok].view(np.int64), b[ok].view(np.int64))


FIELDS = arrays(np.float64, st.tuples(st.integers(0, 40), st.just(3)),
                elements=st.one_of(st.floats(-2, 2, width=64), ANY, st.sampled_from([0.0, -0.0, 1e-300, 1e300])))


@settings(max_examples=150, deadline=None)
@given(QUATS, st.data(), st.sampled_from(["ned", "enu"]), st.sampled_from(["z-down", "z-up"]))
def test_compiled_attitude_is_the_numpy_blocks(q, data, earth, frame):
    """fusion._attitude through its two C passes gives the numpy blocks' bits, for any quaternion and field."""
    from ecompass import compiled
    from ecompass.fusion import _attitude

    if compiled.kernel("ecompass_fused_attitude_args") is None:
        pytest.skip("the compiled kernels are not built")
    m = data.draw(arrays(np.float64, (len(q), 3), elements=st.one_of(st.floats(-2, 2, width=64), ANY)))
    got, want = _numpy_too(lambda: _attitude(q, m, earth, frame))
    for a, b in zip(got, want):
        _same_bits(a, b)


def test_compiled_attitude_over_several_blocks():
    from ecompass.fusion import BLOCK_ROWS, _attitude

    rng = np.random.default_rng(11)
    n = 2 * BLOCK_ROWS + 5
    q = rng.standard_normal((n, 4))
    q[::50] = 0.0
    m = rng.standard_normal((n, 3))
    for earth in ("ned", "enu"):
        got, want = _numpy_too(lambda: _attitude(q, m, earth, "z-down"))
        for a, b in zip(got, want):
            _same_bits(a, b)


ROWS3 = arrays(np.float64, st.tuples(st.integers(0, 60), st.just(3)),
               elements=st.one_of(st.floats(-1e3, 1e3, width=64), ANY, st.sampled_from([0.0, -0.0, 1e-300, 1e308])))


@settings(max_examples=100, deadline=None)
@given(ROWS3, st.integers(0, 2 ** 32 - 1))
def test_compiled_running_sums_are_the_numpy_steps(g, seed):
    """The gyro stage's trapezoid integral and window means through C add in np.cumsum's order."""
    from ecompass import compiled

    if compiled.kernel("ecompass_window_means") is None:
        pytest.skip("the compiled kernels are not built")
    rng = np.random.default_rng(seed)
    g = np.concatenate([g, rng.standard_normal((int(rng.integers(0, 300)), 3)) * 10.0 ** rng.uniform(-6, 6)])
    t = np.cumsum(rng.uniform(0.001, 0.02, len(g)))
    width = int(rng.integers(1, 40))
    got, want = _numpy_too(lambda: (gc._trapezoid_cumsum(t, g), gc._window_means(g, width) if width <= len(g)
                                    else np.zeros((3, 0))))
    for a, b in zip(got, want):
        _same_bits(a, b)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 400), st.integers(0, 2 ** 32 - 1))
def test_compiled_relative_rotations_are_einsum_and_rotvec(m, seed):
    from ecompass import compiled

    if compiled.kernel("ecompass_relative_rotation_args") is None:
        pytest.skip("the compiled kernels are not built")
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((2 * m, 4))
    r = quat.matrices(q / np.linalg.norm(q, axis=1, keepdims=True))
    r[rng.random(2 * m) < 0.02] += rng.standard_normal((3, 3)) * 1e-3      # not quite rotations
    ra, rb = r[:m], r[m:]
    want = gc._rotvec(np.einsum("mji,mjk->mik", ra, rb))
    _same_bits(gc.relative_rotvec(ra, rb), want)


@settings(max_examples=100, deadline=None)
@given(st.integers(1, 9), st.integers(0, 200), ROWS3, st.integers(0, 2 ** 32 - 1))
def test_compiled_block_means_are_the_numpy_steps(k, m, extra, seed):
    """gyro_orientation's scaled, zeroed block means, and fuse's specific force, are the numpy steps' bits."""
    from ecompass import compiled
    from ecompass.calibration_gyro_check import _block_mean
    from ecompass.conventions import STANDARD_GRAVITY
    from ecompass.fusion import _clean, _specific_force

    kern = compiled.kernel("ecompass_block_means")
    if kern is None:
        pytest.skip("the compiled kernels are not built")
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((m * k, 3)) * 10.0 ** rng.uniform(-3, 3)
    x[rng.random(len(x)) < 0.05, int(rng.integers(0, 3))] = rng.choice([np.nan, np.inf, -np.inf, 1e308])
    x = np.concatenate([x, extra[:len(x)]]) if len(extra) and len(x) else x
    m = len(x) // k
    for scale in (1.0, -STANDARD_GRAVITY):
        with np.errstate(all="ignore"):
            want = np.array(x) * scale if scale != 1.0 else np.array(x)
            want[~row_finite(want)] = 0.0
            want = _block_mean(want, k, m)
        got = np.empty((m, 3))
        kern(m, k, compiled.address(np.ascontiguousarray(x)), scale, compiled.address(got))
        _same_bits(got, want)
    with np.errstate(all="ignore"):
        _same_bits(_specific_force(x), _clean(-x * STANDARD_GRAVITY))


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 300), st.integers(1, 2000), st.integers(0, 2 ** 32 - 1))
def test_interpolate_through_the_column_kernel_is_stack_and_normalise(m, n, seed):
    from ecompass import quaternion as quat

    rng = np.random.default_rng(seed)
    ts = np.cumsum(rng.uniform(0.01, 0.03, m))
    q = rng.standard_normal((m, 4))
    q[rng.random(m) < 0.03] = np.nan
    td = np.sort(rng.uniform(ts[0] - 0.1, ts[-1] + 0.1, n))
    got, want = _numpy_too(lambda: quat.interpolate(ts, q, td))
    _same_bits(got, want)


def test_shared_time_step_is_each_parts_own():
    from ecompass.fusion import sample_time
    from ecompass.heading_run import _time_step

    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.002, 0.005, 5000))
    ts = _time_step(t)
    assert ts == gc.median_step(t) == sample_time(t) == float(np.median(np.diff(t)))
    t_bad = t.copy()
    t_bad[10] = np.nan
    assert _time_step(t_bad) is None and _time_step(t[:1]) is None
    assert _time_step(np.zeros(10)) is None       # not increasing: each part refuses it itself


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 300), st.integers(0, 2000), st.integers(0, 2 ** 32 - 1), st.booleans())
def test_compiled_interpolation_is_np_interp(m, n, seed, shuffle):
    """interpolate's one-pass kernel gives np.interp's numbers on each component (then normalised), with
    NaN/inf in the quaternions, times on the knots, outside them and out of order."""
    from ecompass import quaternion as quat

    rng = np.random.default_rng(seed)
    ts = np.cumsum(rng.uniform(1e-4, 0.03, m)) - 5.0
    q = rng.standard_normal((m, 4)) * 10.0 ** rng.uniform(-3, 3)
    q[rng.random(m) < 0.05] = np.nan
    q[rng.random(m) < 0.03, int(rng.integers(0, 4))] = rng.choice([np.inf, -np.inf, 0.0, -0.0])
    td = rng.uniform(ts[0] - 0.1, ts[-1] + 0.1, n)
    td[rng.random(n) < 0.1] = rng.choice(ts, int(np.count_nonzero(rng.random(n) < 0.1)) or 1)[0]
    td = td if shuffle else np.sort(td)
    got, want = _numpy_too(lambda: quat.interpolate(ts, q, td))
    _same_bits(got, want)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, (3, 3), elements=st.one_of(st.floats(-1e3, 1e3, width=64), ANY,
                                                      st.sampled_from([0.0, -0.0]))))
def test_stacked_axis_scores_are_the_one_at_a_time_products(a):
    """resolve_gyro's 48 axis-map scores from one stacked product equal the former loop's, and pick the same map."""
    with np.errstate(all="ignore"):
        old = [float(np.trace(p.T @ a.T)) for p in gc._signed_perms()]
        perms = gc._perm_stack()
        new = [float(v) for v in np.trace(np.matmul(perms.transpose(0, 2, 1), a.T), axis1=1, axis2=2)]
    assert all(x == y or (np.isnan(x) and np.isnan(y)) for x, y in zip(old, new))
    assert max(range(48), key=lambda j: old[j]) == max(range(48), key=lambda j: new[j])
