"""Fleet throughput: logs per second serially and on a local Dask cluster of 2 workers, in one run.

Usage: ``python bench/fleet.py [--logs N] [--samples N]``. Writes a generated fleet
(``tests/fleet_logs.py``: ULog and DataFlash, 20 vehicles, the test fleet's mix of
faults) into a temporary folder, then

1. checks every log serially in this process (one BLAS thread, as a worker has),
   with the per-log cost split into read, calibrate and report;
2. checks them again with ``ecompass fleet`` on a LocalCluster of 2 worker processes
   (the cluster is started first and its start-up time printed apart);
3. prints the speedup (target: 1.7x on 2 cores) and the projection to 10^4 and 10^6
   logs in worker-hours.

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

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        logs = write_fleet(tmp / "logs", args.logs, n=args.samples)
        print(f"generated {len(logs)} logs ({args.samples} samples each) in {time.perf_counter() - t:.1f} s")

        t0 = time.perf_counter()
        parts = {"read": [], "calibrate": [], "report": []}
        for path, _ in logs:
            rows = log_health(path, file_hash(path))
            for k in parts:
                parts[k].append(sum(r.get(f"{k}_s") or 0.0 for r in rows))
        serial_s = time.perf_counter() - t0
        serial_rate = len(logs) / serial_s

        t = time.perf_counter()
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None)
        client = Client(cluster)
        start_s = time.perf_counter() - t
        try:
            addr = cluster.scheduler_address
            res = run_fleet([str(tmp / "logs")], str(tmp / "out.parquet"), scheduler=addr, progress=False)
        finally:
            client.close()
            cluster.close()
        cluster_rate = res.processed / res.seconds

    per = {k: float(np.mean(v)) for k, v in parts.items()}
    total = sum(per.values())
    print()
    print("| run | logs | wall (s) | logs/s |")
    print("|---|---|---|---|")
    print(f"| serial, this process | {len(logs)} | {serial_s:.1f} | {serial_rate:.3f} |")
    print(f"| LocalCluster, 2 workers (start-up {start_s:.1f} s not included) | {res.processed} | "
          f"{res.seconds:.1f} | {cluster_rate:.3f} |")
    print(f"\nspeedup: {cluster_rate / serial_rate:.2f}x (target 1.7x on 2 cores)")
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
