"""Row norms and largest components (ecompass.rows): the numbers of the numpy expressions they replace.

The compiled kernels stand in for ``np.linalg.norm(v, axis=1)`` and
``np.nanmax(np.abs(v), axis=1, initial=0.0)`` on the heading path: they must
give the same bits (signs of zero and NaN included), or the heading, its
refusals and the disturbance flags would move.
"""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ecompass import compiled
from ecompass.fusion import MERGE_GAP_S, spans
from ecompass.normalise import to_body_axes
from ecompass.rows import row_max_abs, row_norm, take_rows


def same_bits(a, b):
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return a.shape == b.shape and np.array_equal(np.isnan(a), np.isnan(b)) and \
        np.array_equal(a.view(np.int64)[~np.isnan(a)], b.view(np.int64)[~np.isnan(b)])


def numpy_max_abs(v):
    with np.errstate(invalid="ignore"):
        return np.nanmax(np.abs(np.asarray(v, float)), axis=1, initial=0.0)


ANY = st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, -0.0, 5e-324, 1e-200, 1e200])


@settings(max_examples=150, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 60), st.just(3)), elements=ANY))
def test_row_norm_and_max_are_the_numpy_bits(v):
    with np.errstate(all="ignore"):
        ref = np.linalg.norm(v, axis=1)
    assert same_bits(row_norm(v), ref)
    assert same_bits(row_max_abs(v), numpy_max_abs(v))


def test_random_rows_strided_and_other_layouts():
    rng = np.random.default_rng(4)
    v = rng.standard_normal((100_000, 3)) * rng.uniform(1e-3, 1e3, (100_000, 1))
    v[::997] = np.nan
    v[1::991, 2] = -np.inf
    ref = np.linalg.norm(v, axis=1)
    for w, r in ((v, ref), (v[::3], ref[::3]), (v[::-1], ref[::-1]), (np.asfortranarray(v), ref),
                 (np.broadcast_to(v[5], (7, 3)), np.full(7, ref[5])), (v.tolist()[:50], ref[:50])):
        assert same_bits(row_norm(w), r)
        assert same_bits(row_max_abs(w), numpy_max_abs(w))
    assert row_norm(np.zeros((0, 3))).shape == (0,)
    # Not rows of 3: the numpy expression itself.
    assert same_bits(row_norm(v[:, :2]), np.linalg.norm(v[:, :2], axis=1))


def test_kernels_are_used_where_built():
    if compiled.columns() is None:
        pytest.skip("compiled kernels not built (no C compiler at install)")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")      # the kernel: no overflow warning from the squares
        assert row_norm(np.array([[1e200, 0.0, 0.0]]))[0] == np.inf


def loop_spans(t, flag, merge_gap_s=MERGE_GAP_S):
    """The span merge as a loop over runs (the code before it worked on whole arrays)."""
    flag = np.asarray(flag, bool)
    if not flag.any():
        return []
    d = np.diff(np.concatenate([[0], flag.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    out = []
    for a, b in zip(starts, stops):
        if out and t[a] - out[-1][1] < merge_gap_s:
            out[-1][1] = float(t[b])
        else:
            out.append([float(t[a]), float(t[b])])
    return [tuple(s) for s in out]


@settings(max_examples=200, deadline=None)
@given(st.lists(st.booleans(), min_size=0, max_size=80), st.floats(0.0, 3.0),
       st.lists(st.floats(0.0, 2.0) | st.just(float("nan")), min_size=80, max_size=80))
def test_spans_match_the_loop(bits, gap, steps):
    t = np.cumsum(np.asarray(steps[:len(bits)], float))
    flag = np.asarray(bits, bool)
    got, want = spans(t, flag, gap), loop_spans(t, flag, gap)
    assert len(got) == len(want) and np.array_equal(np.array(got, float), np.array(want, float), equal_nan=True)


MAPS = ["x,y,z", "y,x,-z", "-x,-y,z", "z,x,y"]


@settings(max_examples=150, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 40), st.just(3)), elements=ANY), st.sampled_from(MAPS))
def test_axis_map_gives_the_matmul_bits(v, spec):
    # The identity skips the product only where it is v itself: a NaN, inf or -0.0 anywhere takes the product.
    from ecompass.conventions import parse_axes

    p = parse_axes(spec)
    with np.errstate(all="ignore"):
        assert same_bits(to_body_axes(v, p), v @ p.T)


def test_identity_map_of_clean_rows_is_the_array_itself():
    from ecompass.conventions import parse_axes

    v = np.array([[0.1, -0.2, 0.9], [1.0, 2.0, 3.0]])
    assert to_body_axes(v, parse_axes("x,y,z")) is v
    assert not np.signbit(to_body_axes(np.array([[0.1, -0.0, 0.9]]), parse_axes("x,y,z"))[0, 1])  # -0 + 0 is +0


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(0, 300), st.sampled_from([1, 3, 4]))), st.integers(0, 2 ** 32 - 1))
def test_take_rows_is_the_fancy_index_copy(v, seed):
    rng = np.random.default_rng(seed)
    mask = rng.random(len(v)) < 0.7
    idx = rng.integers(0, len(v), size=rng.integers(0, 2 * len(v) + 1)) if len(v) else np.zeros(0, int)
    for rows in (mask, idx, np.flatnonzero(mask)):
        got = take_rows(v, rows)
        assert same_bits(got, v[rows]) and got.flags.c_contiguous
    # Non-contiguous input (a column slice or reversed rows) gives the same rows too.
    assert same_bits(take_rows(v[::-1], mask), v[::-1][mask])
