"""Row-by-row work split over two cores: the first half of the rows here, the second in one more thread.

The compiled kernels (:mod:`ecompass.compiled`, called through ctypes, which
lets go of the GIL) and numpy's ufuncs on large arrays run without the GIL,
so two threads that each take half of the rows take about half the wall
time. Each row is computed by the same operations as in one pass, so the
numbers are the same bits (tested against one thread). The extra thread is
started and joined within the call: nothing is left running.
"""
from __future__ import annotations

import os
import threading

#: Threads for one call: the machine's cores, at most 2.
THREADS = min(2, os.cpu_count() or 1)
#: Fewer rows than this run in one thread: starting a thread (about 0.1 ms) would cost more than it saves
#: (one C pass per row, as the triad quaternion: two threads won from 7*10^4 rows, idle).
MIN_ROWS = 1 << 16


def split_rows(n: int, work, min_rows: int | None = None) -> None:
    """Call ``work(start, stop)`` for the rows ``[0, n)``: in two halves at once from ``min_rows`` rows.

    Parameters
    ----------
    n : int
        Number of rows.
    work : callable
        ``work(start, stop)`` computes rows ``start:stop`` into its outputs; the two calls must not
        write the same rows. An exception in either is raised here, after both have ended.
    min_rows : int, optional
        Fewer rows run in this thread only; default :data:`MIN_ROWS`. Work that goes back to Python
        between short blocks needs more rows before a second thread pays.
    """
    if THREADS < 2 or n < (MIN_ROWS if min_rows is None else min_rows):
        work(0, n)
        return
    cut = n // 2
    failed = []

    def second():
        try:
            work(cut, n)
        except BaseException as e:          # raised in the caller's thread below
            failed.append(e)

    t = threading.Thread(target=second, name="ecompass-rows", daemon=True)
    t.start()
    try:
        work(0, cut)
    finally:
        t.join()
    if failed:
        raise failed[0]
