"""apply_calibration: the known answer, and the blocked path against the plain expression."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from ecompass.apply import CHUNK, ONE_BLOCK, apply_calibration


def test_known_answer():
    m = np.array([[1.0, 2.0, 3.0], [0.5, -0.5, 0.0]])
    b = np.array([0.5, 1.0, 1.5])
    M = np.array([[2.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.5]])
    np.testing.assert_array_equal(apply_calibration(m, b, M), [[1.0, 2.5, 0.75], [0.0, -3.0, -0.75]])
    np.testing.assert_array_equal(apply_calibration(m[0], b, M), [1.0, 2.5, 0.75])


@pytest.mark.parametrize("n", [1, 100, CHUNK, CHUNK + 1, ONE_BLOCK, ONE_BLOCK + 1, ONE_BLOCK + 3 * CHUNK + 7])
def test_blocks_equal_the_plain_expression(n):
    rng = np.random.default_rng(n)
    m = rng.normal(size=(n, 3))
    b = rng.normal(size=3)
    M = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    want = (m - b) @ M.T
    np.testing.assert_array_equal(apply_calibration(m, b, M), want)
    inplace = m.copy()
    assert apply_calibration(inplace, b, M, out=inplace) is inplace
    np.testing.assert_array_equal(inplace, want)
    m[::7] = np.nan                                # NaN stays in its own row
    got = apply_calibration(m, b, M)
    assert np.isnan(got[::7]).all() and np.isfinite(np.delete(got, np.s_[::7], axis=0)).all()


@pytest.mark.parametrize("n", [ONE_BLOCK + 1, ONE_BLOCK + CHUNK + 1, ONE_BLOCK + 2 * CHUNK + 2, 2 * ONE_BLOCK - 1])
def test_no_block_of_one_row(n):
    # A one-row block is a vector product in numpy (another rounding than the rows of
    # the whole product): the blocks must still give (m - b) @ M.T bit for bit.
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        m = rng.normal(size=(n, 3)) * 37.0
        b = rng.normal(size=3)
        M = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
        np.testing.assert_array_equal(apply_calibration(m, b, M), (m - b) @ M.T)
        np.testing.assert_array_equal(apply_calibration(m[::2], b, M), (m[::2] - b) @ M.T)


@pytest.mark.parametrize("n", [3, CHUNK + 2, ONE_BLOCK + 2 * CHUNK + 5])
def test_strided_and_reversed_rows(n):
    # The compiled subtraction takes each block's address from the first row's and the row stride:
    # rows of a wider table, every other row, and rows in reverse order (a negative stride).
    rng = np.random.default_rng(n)
    wide = rng.normal(size=(2 * n, 7))
    b = rng.normal(size=3)
    M = np.eye(3) + 0.2 * rng.normal(size=(3, 3))
    for m in (wide[:, 2:5], wide[::2, 1:4], wide[::-1, 4:7], np.ascontiguousarray(wide[:, :3])[::-1]):
        np.testing.assert_array_equal(apply_calibration(m, b, M), (m - b) @ M.T)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 * ONE_BLOCK + 3 * CHUNK), st.sampled_from([1, 2, -1]), st.integers(0, 2 ** 32 - 1))
def test_any_size_gives_the_product_bit_for_bit(n, step, seed):
    # One block up to ONE_BLOCK rows, blocks of CHUNK beyond: always (m - b) @ M.T, as one product gives it.
    rng = np.random.default_rng(seed)
    m = (rng.normal(size=(abs(step) * n, 3)) * 10.0 ** rng.integers(-3, 4))[::step]
    b = rng.normal(size=3)
    M = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
    assert apply_calibration(m, b, M).tobytes() == ((m - b) @ M.T).tobytes()
