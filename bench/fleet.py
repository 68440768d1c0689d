"""Fleet throughput: logs per second serially and on a local Dask cluster of 2 workers, in one run.

Usage: ``python bench/fleet.py [--logs N] [--samples N]``. Writes a generated fleet
(``tests/fleet_logs.py``: ULog and DataFlash, 20 vehicles, the test fleet's mix of
faults) into a temporary folder, then

1. checks every log serially in this process (one BLAS thread, as a worker has),
   with the per-log cost split into read, calibrate and report;
2. checks them again with ``ecompass fleet``'s engine on a LocalCluster of 2 worker
   processes (started first; its start-up time is printed apart);
3. prints the speedup (target: 1.7x on 2 cores) and the projection to 10^4 and 10^6
   logs in worker-hours.

Both runs are measured the same way: one log is checked before the clock starts (in
this process, and on each worker), so neither pays the first imports; each worker's
and this process's BLAS thread count is printed. The machine's load average is
printed before and after: on a shared machine the wall-clock ratio means little under
load, so the CPU seconds per log of both runs are printed too (workers and this
process), with the speedup they would allow on 2 otherwise idle cores.
Times are measured on this machine, as it is loaded; nothing is asserted.
"""
from __future__ import annotations

import os

# One BLAS thread in this process too, as the cluster's workers have (their nanny sets it).
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "src"))


def blas_threads() -> str:
    """BLAS libraries and their thread counts in this process (threadpoolctl), or why unknown."""
    try:
        from threadpoolctl import threadpool_info
    except ImportError:
        return "unknown (no threadpoolctl)"
    import numpy  # noqa: F401  (loads the BLAS)

    got = [f"{i.get('internal_api')} {i.get('num_threads')}" for i in threadpool_info() if i.get("user_api") == "blas"]
    return ", ".join(got) or "none loaded"


def warm(path: str) -> str:
    """Check one log (imports and first-call costs), return the BLAS threads (runs on a worker too)."""
    from ecompass.fleet.health import file_hash, log_health

    log_health(path, file_hash(path))
    return blas_threads()


def cpu_s() -> float:
    """CPU seconds this process has used (runs on a worker too)."""
    return time.process_time()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=40, help="logs in the generated fleet (default 40)")
    ap.add_argument("--samples", type=int, default=300, help="magnetometer samples per log (default 300, 30 s)")
    args = ap.parse_args(argv)

    from distributed import Client, LocalCluster
    import numpy as np

    from ecompass.fleet.engine import run_fleet
    from ecompass.fleet.health import file_hash, log_health
    from fleet_logs import write_fleet

    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        logs = write_fleet(tmp / "logs", args.logs, n=args.samples)
        print(f"generated {len(logs)} logs ({args.samples} samples each) in {time.perf_counter() - t:.1f} s")
        first = next(p for p, s in logs if not s.broken)
        print(f"BLAS threads, this process: {warm(first)}")

        t0, c0 = time.perf_counter(), time.process_time()
        parts = {"read": [], "calibrate": [], "report": []}
        for path, _ in logs:
            rows = log_health(path, file_hash(path))
            for k in parts:
                parts[k].append(sum(r.get(f"{k}_s") or 0.0 for r in rows))
        serial_s = time.perf_counter() - t0
        serial_cpu = time.process_time() - c0
        serial_rate = len(logs) / serial_s

        t = time.perf_counter()
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        client = Client(cluster)
        start_s = time.perf_counter() - t
        try:
            for w, threads in client.run(warm, first).items():
                print(f"BLAS threads, worker {w}: {threads}")
            addr = cluster.scheduler_address
            w0, m0 = client.run(cpu_s), time.process_time()
            res = run_fleet([str(tmp / "logs")], str(tmp / "out.parquet"), scheduler=addr, progress=False)
            w1, m1 = client.run(cpu_s), time.process_time()
            worker_cpu = sum(w1[w] - w0[w] for w in w1)
            client_cpu = m1 - m0
        finally:
            client.close()
            cluster.close()
        cluster_rate = res.processed / res.seconds
    load1 = os.getloadavg()

    per = {k: float(np.mean(v)) for k, v in parts.items()}
    total = sum(per.values())
    print()
    print("| run | logs | wall (s) | logs/s |")
    print("|---|---|---|---|")
    print(f"| serial, this process | {len(logs)} | {serial_s:.1f} | {serial_rate:.3f} |")
    print(f"| LocalCluster, 2 workers (start-up {start_s:.1f} s not included) | {res.processed} | "
          f"{res.seconds:.1f} | {cluster_rate:.3f} |")
    print(f"\nspeedup: {cluster_rate / serial_rate:.2f}x wall clock (target 1.7x on 2 cores)")
    # Under others' load the wall clock says more about them than about the engine; CPU seconds per log do not.
    per_serial, per_cluster = serial_cpu / len(logs), (worker_cpu + client_cpu) / res.processed
    print(f"CPU per log: serial {per_serial:.3f} s; cluster {per_cluster:.3f} s (workers "
          f"{worker_cpu / res.processed:.3f} s + this process {client_cpu / res.processed:.3f} s); "
          f"on 2 otherwise idle cores the speedup could be at most {2 * per_serial / per_cluster:.2f}x")
    print(f"load average (1, 5, 15 min) before: {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; "
          f"after: {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    print("\nper-log cost (serial, mean):")
    for k, v in per.items():
        print(f"  {k:9s} {v:.3f} s ({100 * v / total:.0f} %)")
    per_worker_hour = 3600.0 * cluster_rate / 2
    print(f"\nthroughput: {per_worker_hour:.0f} logs per worker-hour (cluster rate / 2 workers)")
    for n in (10 ** 4, 10 ** 6):
        print(f"  {n:>9,d} logs: {n / per_worker_hour:,.1f} worker-hours "
              f"({n / per_worker_hour / 2:,.1f} h on these 2 workers)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
