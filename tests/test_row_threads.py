"""Row-wise kernels on two threads (ecompass.row_threads): the same bits as one thread, and nothing left running."""
import threading

import numpy as np
import pytest
from test_heading_kernel import assert_bits, edge_cases, strided_inputs

from ecompass import compiled, row_threads
from ecompass import heading as heading_mod
from ecompass import quaternion as quat
from ecompass.heading import attitude_deg, heading_deg


def _both(monkeypatch, fn, *args):
    """``fn(*args)`` on one thread, then split in two from the first row on."""
    monkeypatch.setattr(row_threads, "THREADS", 1)
    one = fn(*args)
    monkeypatch.setattr(row_threads, "THREADS", 2)
    monkeypatch.setattr(row_threads, "MIN_ROWS", 1)
    monkeypatch.setattr(heading_mod, "THREAD_MIN_ROWS", 1)
    return one, fn(*args)


def _all(d, m):
    with np.errstate(all="ignore"):
        return (*attitude_deg(d, m, "z-up"), *attitude_deg(d, m, "z-down"), heading_deg(d, m),
                quat.from_triad(d, m, "ned"), quat.from_triad(d, m, "enu"))


@pytest.mark.skipif(compiled.columns() is None, reason="compiled kernels not built")
@pytest.mark.parametrize("layout", [k for k in strided_inputs() if k not in ("one down vector", "one field vector")])
def test_two_threads_give_the_bits_of_one(layout, monkeypatch):
    # Random rows with every edge case (wrap, NaN, inf, zero, vertical +x, field along gravity) among
    # them, in every memory layout, cut in two at an odd row.
    d, m = strided_inputs()[layout]
    one, two = _both(monkeypatch, _all, d, m)
    for a, b in zip(one, two):
        assert_bits(a, b)


@pytest.mark.skipif(compiled.columns() is None, reason="compiled kernels not built")
def test_the_edge_rows_alone_and_around_the_cut(monkeypatch):
    d, m = edge_cases()
    for k in (1, 2, 3, len(d)):
        one, two = _both(monkeypatch, _all, d[:k], m[:k])
        for a, b in zip(one, two):
            assert_bits(a, b)
    h = _both(monkeypatch, heading_deg, d, m)[1]
    assert h[0] == 0.0 and h[1] == 0.0 and np.isnan(h[9])      # north, -0.0 not 360, field along gravity


def test_split_rows_covers_every_row_once_and_raises_the_threads_error(monkeypatch):
    monkeypatch.setattr(row_threads, "THREADS", 2)
    monkeypatch.setattr(row_threads, "MIN_ROWS", 4)
    hits = np.zeros(101, int)
    names = set()

    def work(a, b):
        hits[a:b] += 1
        names.add(threading.current_thread().name)
    before = threading.active_count()
    row_threads.split_rows(101, work)
    assert (hits == 1).all() and len(names) == 2
    row_threads.split_rows(3, work)                  # below MIN_ROWS: this thread only
    assert hits[:3].tolist() == [2, 2, 2]
    names.clear()
    row_threads.split_rows(101, work, min_rows=200)  # a caller's own, higher bar
    assert (hits == [3] * 3 + [2] * 98).all() and names == {threading.current_thread().name}

    def fails(a, b):
        if a > 0:
            raise ValueError("second half")
    with pytest.raises(ValueError, match="second half"):
        row_threads.split_rows(101, fails)
    assert threading.active_count() == before
