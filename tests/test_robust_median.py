"""The fits' fast median (fit.robust._median_finite) is np.median, bit for bit."""
import numpy as np
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from ecompass.fit.robust import _median_finite, mad_sigma, median

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=300, deadline=None)
@given(arrays(np.float64, st.integers(1, 40), elements=finite | st.sampled_from([0.0, -0.0, 1.0, -1.0])))
def test_same_bits_as_np_median(a):
    with np.errstate(over="ignore"):       # two huge middle values: both overflow to inf the same way
        want = np.median(a)
        got = _median_finite(a.copy())
    assert np.array_equal(got, want, equal_nan=True) and np.signbit(got) == np.signbit(want)


def test_mad_sigma_known_values():
    # Residuals 1..9 and a wild one: median 5.5, absolute deviations' median 2.5.
    r = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 1e6, np.nan])
    assert mad_sigma(r) == 1.4826 * 2.5
    assert mad_sigma(np.array([3.0])) == 0.0


def test_scatter_of_design_rows_given_is_the_same():
    # The algebraic fit of one chunk makes its design rows once for all its passes.
    from ecompass.fit.ellipsoid import design
    from ecompass.fit.robust import conditioning, scatter
    rng = np.random.default_rng(3)
    mag = rng.standard_normal((2000, 3)) * [0.3, 0.25, 0.2] + [0.1, -0.05, 0.2]
    centre, scale = conditioning(mag)
    for model in ("offset", "diagonal", "full"):
        rows = design((mag - centre) / scale, model)
        v = np.linalg.eigh(scatter(mag, centre, scale, model))[1][:, 0]
        for args in ((None, None), (v, 0.3)):
            a = scatter(mag, centre, scale, model, *args)
            b = scatter(mag, centre, scale, model, *args, rows=rows)
            assert a.tobytes() == b.tobytes()


@settings(max_examples=200, deadline=None)
@given(arrays(np.float64, st.integers(0, 3000), elements=finite | st.sampled_from([0.0, -0.0, 1.0, np.nan])))
def test_median_is_np_median(a):
    # Even sizes take the largest below the upper middle element (one partition): ties, zeros of
    # either sign and NaN (np.median's own answer) included, at sizes numpy's selection vectorises.
    with np.errstate(over="ignore", invalid="ignore"):
        want = np.median(a) if a.size else np.nan
        got = median(a) if a.size else np.nan
    assert np.array_equal(got, want, equal_nan=True) and np.signbit(got) == np.signbit(want)
