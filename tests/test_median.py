"""ecompass.median's median and percentile are np.median's and np.percentile's floats, bit for bit (they only
skip numpy.ma and a copy)."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ecompass.median import median, percentile

SPECIAL = [0.0, -0.0, 1.0, -1.0, np.nan, np.inf, -np.inf, 5e-324, -5e-324, 1.7e308, -1.7e308]


def _same(a: float, b: float) -> bool:
    return (np.isnan(a) and np.isnan(b)) or np.float64(a).tobytes() == np.float64(b).tobytes()


@settings(max_examples=400, deadline=None)
@given(arrays(np.float64, st.integers(1, 80), elements=st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                                                   st.sampled_from(SPECIAL))))
def test_median_is_numpys_bits(x):
    with np.errstate(invalid="ignore", over="ignore"):
        want = float(np.median(x))
        assert _same(median(x), want)
        y = x.copy()
        assert _same(median(y, overwrite=True), want)
    # In place: the same values, reordered (numpy's vectorised selection may swap the signs of equal zeros).
    assert sorted(map(repr, y + 0.0)) == sorted(map(repr, x + 0.0))


def test_known_answers():
    assert median(np.array([3.0, 1.0, 2.0])) == 2.0
    assert median(np.array([4.0, 1.0, 3.0, 2.0])) == 2.5
    assert np.isnan(median(np.array([1.0, np.nan, 2.0])))
    # np.mean sums from 0.0: the median of a single -0.0 is +0.0
    assert np.signbit(median(np.array([-0.0]))) == np.signbit(np.median(np.array([-0.0]))) == False  # noqa: E712
    x = np.array([5.0, 4.0, 1.0])
    median(x)
    assert x.tolist() == [5.0, 4.0, 1.0]          # not in place unless asked


def test_other_inputs_go_to_numpy():
    assert median(np.array([1, 2, 3, 4])) == 2.5
    assert median(np.arange(6.0).reshape(2, 3)) == 2.5


PERCENTS = st.floats(0, 100, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.integers(1, 80), elements=st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                                                   st.sampled_from(SPECIAL))),
       st.one_of(PERCENTS, st.integers(0, 100), st.lists(PERCENTS, min_size=1, max_size=4),
                 st.sampled_from([[1, 99], [0, 100], 50])))
def test_percentile_is_numpys_bits(x, q):
    with np.errstate(invalid="ignore", over="ignore"):
        want = np.percentile(x, q)
        got = percentile(x, q)
    assert type(got) is type(want) and np.shape(got) == np.shape(want)
    assert all(_same(a, b) for a, b in zip(np.atleast_1d(got), np.atleast_1d(want)))
    x0 = x.copy()
    with np.errstate(invalid="ignore", over="ignore"):
        percentile(x, q)
    assert x.tobytes() == x0.tobytes()                # the input is not reordered


def test_percentile_known_answers():
    assert percentile(np.arange(101.0), [1, 99]).tolist() == [1.0, 99.0]
    assert percentile(np.array([1.0, 2.0, 3.0, 4.0]), 50) == 2.5
    assert percentile(np.array([0.0, 10.0]), 75) == 7.5
    assert np.isnan(percentile(np.array([1.0, np.nan, 2.0]), 10))
    assert percentile(np.arange(5), 50) == 2.0            # other inputs: np.percentile itself


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 300_000), st.integers(1, 6), st.integers(0, 3), st.integers(0, 2**32 - 1))
def test_median_of_large_arrays_with_ties_is_numpys_bits(n, distinct, nans, seed):
    # numpy's selection takes other paths on large arrays: many ties, signed zeros, a few NaN.
    rng = np.random.default_rng(seed)
    x = rng.choice(np.array([0.0, -0.0, 1.0, -2.5, np.inf, 3.0])[:distinct], size=n)
    x[rng.integers(0, n, size=nans)] = np.nan
    with np.errstate(invalid="ignore"):
        assert _same(median(x), float(np.median(x)))
        y = rng.normal(size=n)
        assert _same(median(y, overwrite=True), float(np.median(y.copy())))
