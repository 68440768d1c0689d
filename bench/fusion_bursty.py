"""A log that arrives in bursts: what bridging its gaps costs (``ecompass.fusion.BRIDGE_MAX_EXTRA``).

A script, not a test: ``python bench/fusion_bursty.py [ROWS] [offline|online]``. The synthetic log is at
1 kHz in pairs of rows: every other step is a 60 ms pause (under ``BRIDGE_MAX_S``), so each bridged pause
would add 59 filter steps, about 30 per recorded row. It turns at 20 deg/s about body z, level, in a
0.5 G field dipping 60 deg. Prints the rows the filter was fed, the gaps bridged and restarted after
(from the note), the wall time of ``fuse()`` and, in a second call, its peak traced allocation (``tracemalloc``: numpy's
arrays; VQF's own C++ buffers are not traced, run under ``/usr/bin/time -v`` for the resident peak).
"""
from __future__ import annotations

import os
import sys
import time
import tracemalloc

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests"))          # the log and the counter the bursty-log test uses
sys.path.insert(0, os.path.join(ROOT, "src"))

from synth import bursty_log, count_filter_rows  # noqa: E402

from ecompass import fuse  # noqa: E402


def main(argv):
    n = int(float(argv[1])) if len(argv) > 1 else 100_000
    mode = argv[2] if len(argv) > 2 else "offline"
    t, down, mag, gyro = bursty_log(n)
    fed = count_filter_rows(mode)
    t0 = time.perf_counter()
    r = fuse(t, down, mag, gyro, mode=mode)
    wall = time.perf_counter() - t0
    runs, rows = len(fed), sum(fed)
    # Again, traced (tracemalloc slows each small allocation, so not timed).
    tracemalloc.start()
    fuse(t, down, mag, gyro, mode=mode)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    note = [m for m in r.messages if "time gap" in m]
    print(f"{n} rows {mode}: filter fed {rows} rows ({rows / n:.2f} per row) in {runs} runs; "
          f"fuse() {wall:.2f} s, traced peak {peak / 2**20:.0f} MiB")
    for m in note:
        print("  " + m[:400])


if __name__ == "__main__":
    main(sys.argv)
