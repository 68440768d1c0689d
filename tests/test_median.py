"""ecompass.median.median is np.median's float, bit for bit (it only skips numpy.ma and a copy)."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ecompass.median import median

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
    assert sorted(map(repr, y)) == sorted(map(repr, x))      # in place: the same values, reordered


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
