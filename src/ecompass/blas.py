"""One BLAS thread around the library's own small linear algebra.

The fit's matrices are tiny (a few thousand rows by a dozen columns, SVDs of
10 x 10). On a loaded machine OpenBLAS's worker threads wait for cores and
made such calls up to 130 times slower than one thread; on an idle machine
one thread is as fast. So the library, not the user, limits BLAS to one
thread around its own calls (threadpoolctl), and restores it afterwards.
"""
from __future__ import annotations

import contextlib
import functools


def one_blas_thread(fn):
    """Decorator: run ``fn`` with BLAS limited to one thread (no-op without threadpoolctl)."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with _limit():
            return fn(*args, **kwargs)
    return wrapper


@contextlib.contextmanager
def _limit():
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield
        return
    with threadpool_limits(limits=1, user_api="blas"):
        yield
