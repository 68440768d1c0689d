"""RowSizes: the finite (non-zero) norms and their medians that finite_norms and median give, shared by the checks."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ecompass import physical
from ecompass.conventions import detect_accel_units, detect_mag_units
from ecompass.median import median
from ecompass.rows import RowSizes, finite_norms

ROWS = arrays(np.float64, st.tuples(st.integers(0, 60), st.just(3)),
              elements=st.one_of(st.floats(-50, 50), st.sampled_from([0.0, -0.0, np.nan, np.inf, 1e300])))


def _same(a, b):
    return (np.isnan(a) and np.isnan(b)) or np.float64(a).tobytes() == np.float64(b).tobytes()


@settings(max_examples=300, deadline=None)
@given(ROWS, st.integers(0, 5))
def test_sizes_are_finite_norms_and_their_medians(v, zero_rows):
    v = v.copy()
    v[:zero_rows] = 0.0                                  # all-zero rows: the two selections differ
    s = RowSizes(v)
    for nz in (False, True):
        want = finite_norms(v, nonzero=nz)
        assert s.finite(nz).tobytes() == want.tobytes()
        assert _same(s.median(nz), median(want) if want.size else float("nan"))
    # The checks give what they gave from their own norms.
    for fn in (physical.mixed_units_reason,):
        assert fn(v, "magnetometer", "--mag-units", s) == fn(v, "magnetometer", "--mag-units")
    for det in (detect_accel_units, detect_mag_units):
        try:
            want = det(v)
        except Exception as e:                          # no finite samples: the same refusal
            want = repr(e)
        try:
            got = det(v, s)
        except Exception as e:
            got = repr(e)
        assert repr(got) == repr(want)


@settings(max_examples=100, deadline=None)
@given(ROWS, ROWS)
def test_the_units_check_gives_the_same_with_sizes(down, mag):
    n = min(len(down), len(mag))
    down, mag = down[:n] + np.array([0.0, 0.0, 1.0]), mag[:n] * 0.01
    out = []
    for sizes in ((None, None), (RowSizes(down), RowSizes(mag))):
        try:
            out.append(physical.recorded_units_check(down, mag, "g", 1.0, "gauss", "f.csv", False, *sizes))
        except Exception as e:
            out.append(repr(e))
    assert out[0] == out[1]


def test_sizes_of_another_array_are_not_used():
    v = np.array([[1.0, 2.0, 2.0], [0.0, 0.0, 0.0]])
    s = RowSizes(v)
    w = v * 2
    assert RowSizes.of(v, s) is s and RowSizes.of(w, s) is not s
    assert RowSizes.of(w, s).median() == 3.0 and s.median() == 1.5 and s.median(nonzero=True) == 3.0
    # -v has the norms of v: the same medians, for the other array.
    t = s.same_norms(-v)
    assert t.array is not v and t.median(nonzero=True) == 3.0
