"""Memory benchmark: peak memory of a default ``auto`` fit against the sample count.

A script, not a test: ``python bench/memory.py`` (or ``make bench-memory``).
numpy reports its allocations to ``tracemalloc``, so the peak below is the
most memory the fit holds at once beyond its inputs. The linear stage
streams in chunks and the nonlinear fit works on a thinned subset; what
still grows with N are the per-sample arrays of the quality report
(calibrated field, quasi-static mask), a few times the input itself.
"""
from __future__ import annotations

import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from ecompass.fit import fit_calibration  # noqa: E402
from ecompass.fit import simulate as sim  # noqa: E402
from ecompass.fit.robust import robust_algebraic_fit  # noqa: E402


def measure(fn, *args):
    tracemalloc.start()
    tracemalloc.reset_peak()
    t0 = time.perf_counter()
    fn(*args)
    dt = time.perf_counter() - t0
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak, dt


def main() -> None:
    rows = []
    for n in (10_000, 100_000, 1_000_000):
        rng = np.random.default_rng(3)
        truth = sim.Truth(np.array([0.08, -0.05, 0.12]), sim.soft_iron(0.05, 3), np.eye(3), 0.5, 60.0)
        down, raw, _ = sim.samples(sim.attitudes_sphere(n, rng), truth, rng, 0.002, 0.003)
        inp = down.nbytes + raw.nbytes
        lin, tl = measure(robust_algebraic_fit, raw, "full")
        full, tf = measure(fit_calibration, down, raw)
        rows.append((n, inp, lin, tl, full, tf))
    print("| samples | input (MB) | algebraic stage peak (MB) | auto fit peak (MB) | auto fit peak / input | auto fit time (s) |")
    print("|---|---|---|---|---|---|")
    for n, inp, lin, tl, full, tf in rows:
        print(f"| {n:,} | {inp / 1e6:.1f} | {lin / 1e6:.1f} | {full / 1e6:.1f} | {full / inp:.1f} | {tf:.2f} |")


if __name__ == "__main__":
    main()
