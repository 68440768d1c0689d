"""The closed-form, blocked heading kernels against the plain cross-product form they replaced.

The reference below is the former implementation (``np.cross`` on whole
arrays, normalised intermediates); the kernels must give the same numbers to
1e-9 deg, and NaN at the same rows, on random and edge-case inputs.
"""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ecompass import heading
from ecompass.heading import CHUNK, attitude_deg, heading_deg, roll_pitch_deg


def _unit(v):
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)


def reference_heading(down, mag):
    d = _unit(np.atleast_2d(np.asarray(down, float)))
    e = _unit(np.cross(d, np.atleast_2d(np.asarray(mag, float))))
    n = np.cross(e, d)
    with np.errstate(invalid="ignore"):
        h = np.degrees(np.arctan2(e[:, 0], n[:, 0]))
        h = np.where(np.hypot(e[:, 0], n[:, 0]) > heading.MIN_HORIZONTAL, h, np.nan)
    h = np.where(h < 0, h + 360.0, h)
    return np.where(h >= 360.0, h - 360.0, h)


def reference_roll_pitch(down, frame):
    d = _unit(np.atleast_2d(np.asarray(down, float)))
    pitch = np.degrees(np.arcsin(np.clip(-d[:, 0], -1.0, 1.0)))
    s = 1.0 if frame == "z-down" else -1.0
    return np.degrees(np.arctan2(s * d[:, 1], s * d[:, 2])), pitch


def circ_diff(a, b):
    return np.abs((a - b + 180.0) % 360.0 - 180.0)


def assert_same(got, want, tol=1e-9):
    nan = np.isnan(want)
    assert np.array_equal(np.isnan(got), nan), np.flatnonzero(np.isnan(got) != nan)[:10]
    if (~nan).any():
        assert circ_diff(got[~nan], want[~nan]).max() <= tol


def edge_cases():
    """Rows that hit every branch: wrap, NaN, inf, zero, vertical +x, field parallel to gravity."""
    z = [0.0, 0.0, 1.0]
    rows = [
        (z, [0.25, 0.0, 0.43]),                    # north: heading 0
        (z, [0.25, -0.0, 0.43]),                   # -0.0: must not come out as 360
        (z, [0.25, 1e-300, 0.43]),                 # a hair below 360 / above 0
        (z, [0.25, -1e-300, 0.43]),
        (z, [0.25, 1e-17, 0.43]),
        (z, [0.25, -1e-17, 0.43]),
        (z, [-0.25, 0.0, 0.43]),                   # south: 180
        (z, [0.0, -0.25, 0.43]),                   # east: 90 (N'x = 0 exactly)
        (z, [0.0, 0.25, 0.43]),                    # west: 270
        (z, [0.0, 0.0, 0.5]),                      # field parallel to gravity: E' = 0
        ([0.0, 0.5, 1.0], [0.0, 0.25, 0.5]),       # parallel, tilted (exactly)
        (z, [0.0, 0.0, 0.0]),                      # zero field
        ([0.0, 0.0, 0.0], [0.2, 0.0, 0.4]),        # zero gravity
        ([1.0, 0.0, 0.0], [0.2, 0.1, 0.4]),        # +x straight down
        ([-1.0, 0.0, 0.0], [0.2, 0.1, 0.4]),       # +x straight up
        ([-1.0, 0.0, 0.01], [0.4, 0.1, 0.2]),      # nearly vertical, still a heading
        ([-1.0, 1e-5, 0.0], [0.4, 0.1, 0.2]),      # within the 1e-4 limit: none
        ([np.nan, 0.0, 1.0], [0.2, 0.0, 0.4]),
        (z, [0.2, np.nan, 0.4]),
        ([np.inf, 0.0, 1.0], [0.2, 0.0, 0.4]),
        (z, [np.inf, 0.0, 0.4]),
        (z, [0.2, -np.inf, 0.4]),
        (z, [0.2, 0.1, np.inf]),
        ([0.0, -9.81, 0.0], [0.2, 0.1, 0.4]),      # 90 deg bank, m/s2 scale
        ([0.0, 0.0, -1.0], [0.2, 0.1, 0.4]),       # upside down
    ]
    d, m = (np.array(x, float) for x in zip(*rows))
    return d, m


def test_edge_cases_match_reference():
    d, m = edge_cases()
    with np.errstate(invalid="ignore"):
        want = reference_heading(d, m)
    got = heading_deg(d, m)
    assert_same(got, want)
    assert np.all((got[np.isfinite(got)] >= 0) & (got[np.isfinite(got)] < 360))
    assert got[0] == 0.0 and got[1] == 0.0 and got[6] == 180.0
    assert np.isnan(got[9:15]).all() and np.isfinite(got[15]) and np.isnan(got[16])


@pytest.mark.parametrize("frame", ["z-down", "z-up"])
def test_attitude_matches_reference(frame):
    rng = np.random.default_rng(7)
    n = 3 * CHUNK + 17                           # several blocks and a short last one
    d = rng.normal(size=(n, 3)) * rng.uniform(0.01, 10, (n, 1))
    m = rng.normal(size=(n, 3)) * 0.5
    ed, em = edge_cases()
    d[5:5 + len(ed)], m[5:5 + len(em)] = ed, em   # edge cases inside a block of good rows
    d[-len(ed):], m[-len(em):] = ed, em
    with np.errstate(invalid="ignore"):
        want_h = reference_heading(d, m)
        want_r, want_p = reference_roll_pitch(d, frame)
    h, r, p = attitude_deg(d, m, frame)
    assert_same(h, want_h)
    assert_same(heading_deg(d, m), want_h)
    finite = np.all(np.isfinite(d), axis=1)
    assert_same(r, np.where(finite, want_r, np.nan))
    assert_same(p, want_p)


@settings(max_examples=200, deadline=None)
@given(arrays(float, (40, 6), elements=st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)))
def test_random_rows_match_reference(a):
    a = np.where(np.abs(a) < 1e-6, 0.0, a)      # no underflow: sensor values are not 1e-300
    d, m = a[:, :3], a[:, 3:]
    with np.errstate(invalid="ignore", divide="ignore"):
        want = reference_heading(d, m)
    # Where the field is within 1e-6 of parallel to gravity the reference itself
    # is rounding noise; compare only rows that are well conditioned.
    cross = np.linalg.norm(np.cross(d, m), axis=1)
    scale = np.linalg.norm(d, axis=1) * np.linalg.norm(m, axis=1)
    horiz = np.hypot(d[:, 1], d[:, 2])
    with np.errstate(invalid="ignore", divide="ignore"):
        good = (cross > 1e-6 * scale) & (horiz > 2e-4 * np.linalg.norm(d, axis=1))
    got = heading_deg(d, m)
    assert_same(got[good], want[good], tol=1e-7)
    assert np.all(np.isnan(got) | ((got >= 0) & (got < 360)))


def test_scalar_and_broadcast_inputs():
    down = np.array([0.0, 0.0, 1.0])
    m = np.array([[0.25, 0.0, 0.43], [0.0, -0.25, 0.43]])
    assert heading_deg(down, [0.0, -0.25, 0.43]) == pytest.approx(90.0)
    np.testing.assert_allclose(heading_deg(down[None], m), [0.0, 90.0], atol=1e-12)


def test_roll_pitch_function_agrees_with_attitude():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(1000, 3))
    h, r, p = attitude_deg(d, rng.normal(size=(1000, 3)), "z-up")
    r2, p2 = roll_pitch_deg(d, "z-up")
    np.testing.assert_allclose(r, r2, atol=1e-9)
    np.testing.assert_allclose(p, p2, atol=1e-9)


def test_compute_heading_marks_the_rows_valid_rows_rejects():
    from ecompass.conventions import Conventions
    from ecompass.fit import valid_rows
    from ecompass.normalise import Normalised
    from ecompass.pipeline import compute_heading

    rng = np.random.default_rng(11)
    d = rng.normal(size=(500, 3))
    m = rng.normal(size=(500, 3))
    ed, em = edge_cases()
    d[100:100 + len(ed)], m[100:100 + len(em)] = ed, em
    res = compute_heading(Normalised(np.arange(500.0), d, m, None, Conventions(frame="z-down")))
    with np.errstate(invalid="ignore"):
        want = np.where(valid_rows(d, m), reference_heading(d, m), np.nan)
        want_r, want_p = reference_roll_pitch(d, "z-down")
    assert_same(res.heading_deg, want)
    assert res.unusable == int(np.isnan(want).sum())
    assert_same(res.roll_deg, np.where(np.all(np.isfinite(d), axis=1), want_r, np.nan))
    assert_same(res.pitch_deg, want_p)


# ------------------------------------------------------------ compiled kernels

import os  # noqa: E402

from ecompass import compiled  # noqa: E402


@pytest.fixture
def numpy_only(monkeypatch):
    """Run the numpy blocks: what a build without a C compiler runs."""
    def run(fn, *args):
        monkeypatch.setattr(compiled, "_lib", None)
        try:
            return fn(*args)
        finally:
            monkeypatch.undo()
    return run


def test_compiled_kernels_are_built():
    # `make test` installs with a C compiler: a missing build is a packaging bug there.
    if os.environ.get("ECOMPASS_NO_COMPILED", "") not in ("", "0"):
        pytest.skip("ECOMPASS_NO_COMPILED is set")
    assert compiled.library_path() is not None, "c/host/columns.c was not built at install (no C compiler?)"
    assert compiled.columns() is not None


def assert_bits(a, b):
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.array_equal(a, b, equal_nan=True), np.flatnonzero(~((a == b) | (np.isnan(a) & np.isnan(b))))[:10]
    # -0.0 and 0.0 compare equal: the signs must agree too.
    assert np.array_equal(np.signbit(a), np.signbit(b))


def strided_inputs():
    rng = np.random.default_rng(11)
    n = 2 * CHUNK + 5
    d = rng.normal(size=(n, 3)) * rng.uniform(0.01, 10, (n, 1))
    m = rng.normal(size=(n, 3)) * 0.5
    ed, em = edge_cases()
    d[3:3 + len(ed)], m[3:3 + len(em)] = ed, em
    wide = np.empty((n, 7))
    wide[:, 2:5] = m
    return {
        "contiguous": (d, m),
        "fortran order": (np.asfortranarray(d), np.asfortranarray(m)),
        "rows of a wider table": (d, wide[:, 2:5]),
        "every other row": (d[::2], m[::2]),
        "reversed": (d[::-1], m[::-1]),
        "one down vector": (np.array([0.1, -0.2, 0.97]), m),
        "one field vector": (d, np.array([0.2, 0.05, 0.4])),
        "float32": (d.astype(np.float32), m.astype(np.float32)),
        "one row": (d[:1], m[:1]),
        "empty": (d[:0], m[:0]),
    }


@pytest.mark.skipif(compiled.columns() is None, reason="compiled kernels not built")
@pytest.mark.parametrize("layout", list(strided_inputs()))
@pytest.mark.parametrize("frame", ["z-down", "z-up"])
def test_compiled_kernels_give_the_numpy_bits(layout, frame, numpy_only):
    d, m = strided_inputs()[layout]
    for got, want in zip(attitude_deg(d, m, frame), numpy_only(attitude_deg, d, m, frame)):
        assert_bits(got, want)
    assert_bits(heading_deg(d, m), numpy_only(heading_deg, d, m))


@pytest.mark.skipif(compiled.columns() is None, reason="compiled kernels not built")
@settings(max_examples=200, deadline=None)
@given(arrays(float, (33, 6), elements=st.floats(allow_nan=True, allow_infinity=True)))
def test_compiled_kernels_give_the_numpy_bits_on_any_floats(a):
    # Any doubles at all, subnormals, overflowing products and NaN included.
    d, m = a[:, :3], a[:, 3:]
    saved = compiled._lib
    try:
        compiled._lib = None
        want = attitude_deg(d, m, "z-up"), heading_deg(d, m)
    finally:
        compiled._lib = saved
    got = attitude_deg(d, m, "z-up"), heading_deg(d, m)
    for g, w in zip((*got[0], got[1]), (*want[0], want[1])):
        assert_bits(g, w)


@pytest.mark.parametrize("use_c", [True, False])
def test_a_row_gets_the_same_answer_in_any_block(use_c, monkeypatch):
    # Products that overflow (1e160) or squares that underflow: refused or kept
    # by the same test whether the block's other rows are clean or not.
    if not use_c:
        monkeypatch.setattr(compiled, "_lib", None)
    d = np.tile([0.0, 0.3, 1.0], (4, 1))
    m = np.tile([0.2, 0.1, 0.4], (4, 1))
    m[1] *= 1e160
    m[2] *= 1e-160
    alone = heading_deg(d, m)
    m[3] = np.nan                               # a bad row elsewhere in the block
    together = heading_deg(d, m)
    assert_bits(alone[:3], together[:3])
    assert np.isnan(alone[1]) and np.isfinite(alone[2])


@pytest.mark.skipif(compiled.columns() is None, reason="compiled kernels not built")
@pytest.mark.parametrize("layout", list(strided_inputs()))
@pytest.mark.parametrize("earth", ["ned", "enu"])
def test_compiled_triad_quaternions_give_the_numpy_bits(layout, earth, numpy_only):
    from ecompass import quaternion as quat

    d, m = strided_inputs()[layout]
    if np.ndim(d) == 1 or np.ndim(m) == 1:
        d, m = np.broadcast_arrays(np.atleast_2d(d), np.atleast_2d(m))
    with np.errstate(invalid="ignore", divide="ignore"):
        want = numpy_only(quat.from_triad, d, m, earth)
    assert_bits(quat.from_triad(d, m, earth), want)


@pytest.mark.skipif(compiled.columns() is None, reason="compiled kernels not built")
@settings(max_examples=100, deadline=None)
@given(arrays(float, (17, 6), elements=st.one_of(st.floats(-1e6, 1e6), st.sampled_from([0.0, np.nan, np.inf, -np.inf]))))
def test_compiled_triad_quaternions_give_the_numpy_bits_on_any_floats(a):
    from ecompass import quaternion as quat

    d, m = a[:, :3], a[:, 3:]
    saved = compiled._lib
    try:
        compiled._lib = None
        with np.errstate(all="ignore"):
            want = quat.from_triad(d, m, "enu")
    finally:
        compiled._lib = saved
    assert_bits(quat.from_triad(d, m, "enu"), want)
