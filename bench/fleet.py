"""Fleet throughput: logs per second serially and on a local Dask cluster of 2 workers, in one run.

Usage: ``python bench/fleet.py [--logs N] [--samples N] [--repeat N]`` (run it with ``nice -n 19`` on a
shared machine). Writes a generated fleet (``tests/fleet_logs.py``: ULog and DataFlash, 20
vehicles, the test fleet's mix of faults; 200 logs by default, the tests' fleet: a run's fixed part,
printed below, is then under 1 % of it, as in a fleet of thousands) into a temporary folder, then

1. checks every log serially in this process (one BLAS thread, as a worker has),
   with the per-log cost split into read, calibrate and report;
2. checks them again in two plain processes at once, half the logs each (no Dask):
   the speedup this machine itself allows for two processes, and their CPU per log;
3. checks them with ``ecompass fleet``'s engine on a LocalCluster of 2 worker processes,
   once with the engine's settings (``engine.local_cluster``: ``LOCAL_WORKER_CONFIG`` and the workers' heap frozen) and once with
   Dask's defaults (profiler on, ``MALLOC_TRIM_THRESHOLD_`` set), start-up not included; ``run_fleet`` is
   given the bench's own client (``client=``), so the clock covers what a user's run covers after
   start-up, with one client as in ``ecompass fleet``, not a second one beside it;
4. prints the speedups (target: 1.7x on 2 cores), each engine run's share of the two plain processes' speedup
   in the same repeat (what the machine allowed then), the run's fixed part (from the call to the first
   task's start, and from the last task's end to the return), the CPU seconds per log of every run
   (workers, split into the task thread and the rest, and this process) and the
   projection to 10^4 and 10^6 logs in worker-hours;
5. with ``--repeat N``, runs 1-3 N times in turn (serial, plain, engine, defaults, serial, ...),
   each speedup against the serial run of its own repeat, and prints their best, median and
   worst, and in how many repeats the target was met: one run then shows whether the target holds or was one
   good moment (3 by default).

Every run checks one log before its clock starts (in each process and on each worker), so
none pays the first imports. The machine's load average is printed beside every run: on a
shared machine the wall clock says more about the others than about the engine, the CPU
seconds per log do not. Times are measured on this machine, as it is loaded; nothing is
asserted.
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
from datetime import timezone  # noqa: E402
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


def cpu_split() -> dict:
    """CPU seconds of this process: all threads, and the threads that run Dask tasks (runs on a worker)."""
    import threading

    tasks = {t.native_id for t in threading.enumerate() if "Dask-Default-Threads" in t.name}
    tck = os.sysconf("SC_CLK_TCK")
    task_s = 0.0
    for tid in os.listdir("/proc/self/task"):
        if int(tid) in tasks:
            with open(f"/proc/self/task/{tid}/stat") as f:
                rest = f.read().rsplit(")", 1)[1].split()
            task_s += (int(rest[11]) + int(rest[12])) / tck      # utime + stime, clock ticks
    return {"all": time.process_time(), "task": task_s}


def check_serially(paths) -> dict:
    """Check ``paths`` one after another in this process; wall and CPU seconds and the per-log split."""
    from ecompass.fleet.health import file_hash, log_health

    t0, c0 = time.perf_counter(), time.process_time()
    parts = {"read": [], "calibrate": [], "report": []}
    for path in paths:
        rows = log_health(path, file_hash(path))
        for k in parts:
            parts[k].append(sum(r.get(f"{k}_s") or 0.0 for r in rows))
    return {"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0, "parts": parts}


def two_processes(paths) -> dict:
    """Half the logs each in two plain Python processes started at once (no Dask): wall and CPU seconds."""
    import json
    import subprocess

    procs = [subprocess.Popen([sys.executable, __file__, "--_serial", json.dumps(paths[i::2])],
                              stdout=subprocess.PIPE, text=True) for i in (0, 1)]
    got = [json.loads(p.communicate()[0].strip().splitlines()[-1]) for p in procs]
    return {"wall": max(g["wall"] for g in got), "cpu": sum(g["cpu"] for g in got)}


def on_cluster(logdir: Path, out: Path, first: str, tuned: bool) -> dict:
    """Check the fleet with the engine on a fresh LocalCluster of 2 workers, with the engine's settings or not."""
    from ecompass.fleet.engine import local_cluster, run_fleet

    t = time.perf_counter()
    cluster, client = local_cluster(2, tuned=tuned)
    start_s = time.perf_counter() - t
    try:
        blas = client.run(warm, first)
        w0, m0 = client.run(cpu_split), time.process_time()
        t0 = time.time()
        res = run_fleet([str(logdir)], str(out), client=client, progress=False)
        t1 = time.time()
        w1, m1 = client.run(cpu_split), time.process_time()
    finally:
        client.close()
        cluster.close()
    head, tail = fixed_part(str(out), t0, t1)
    return {"res": res, "start_s": start_s, "blas": blas, "head_s": head, "tail_s": tail,
            "worker_cpu": sum(w1[w]["all"] - w0[w]["all"] for w in w1),
            "task_cpu": sum(w1[w]["task"] - w0[w]["task"] for w in w1), "client_cpu": m1 - m0}


def fixed_part(out: str, t0: float, t1: float) -> tuple:
    """The run's head and tail, s: from ``t0`` (the call) to the first task's start, from the last task's end to
    ``t1`` (the return). From the rows: a log's task ends at its newest ``processed_utc`` and starts its rows'
    ``seconds`` before (the content hash, under 1 ms here, not included)."""
    from datetime import datetime

    from ecompass.fleet.store import read_fleet

    spans = {}
    for r in read_fleet(out).to_pylist():
        end = datetime.strptime(r["processed_utc"], "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=timezone.utc).timestamp()
        e, d = spans.get(r["file"], (0.0, 0.0))
        spans[r["file"]] = (max(e, end), d + (r["seconds"] or 0.0))
    return min(e - d for e, d in spans.values()) - t0, t1 - max(e for e, _ in spans.values())


def load() -> str:
    return f"{os.getloadavg()[0]:.1f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=200, help="logs in the generated fleet (default 200)")
    ap.add_argument("--samples", type=int, default=300, help="magnetometer samples per log (default 300, 30 s)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of all four runs, alternated (default 3); with "
                    "more than one, the best, median and worst speedups are printed")
    ap.add_argument("--_serial", help=argparse.SUPPRESS)         # a child of two_processes: JSON list of logs
    args = ap.parse_args(argv)
    if args._serial:
        import json

        paths = json.loads(args._serial)
        warm(paths[0])
        r = check_serially(paths)
        print(json.dumps({"wall": r["wall"], "cpu": r["cpu"]}))
        return 0

    import numpy as np

    from fleet_logs import write_fleet

    engine, defaults, pair_name = "engine's worker settings", "Dask's defaults", "2 plain processes"
    reps = []                      # per repeat: serial, pair, runs and the table's rows
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        logs = write_fleet(tmp / "logs", args.logs, n=args.samples)
        paths = [str(p) for p, _ in logs]
        n = len(paths)
        print(f"generated {n} logs ({args.samples} samples each) in {time.perf_counter() - t:.1f} s")
        first = next(str(p) for p, s in logs if not s.broken)
        print(f"BLAS threads, this process: {warm(first)}")
        for k in range(args.repeat):
            rows = []              # (run, logs, wall s, CPU s per log, load before, after)
            l0 = load()
            serial = check_serially(paths)
            rows.append(("serial, this process", n, serial["wall"], serial["cpu"] / n, l0, load()))
            l0 = load()
            pair = two_processes(paths)
            rows.append((f"{pair_name} at once, half the logs each (no Dask)", n, pair["wall"], pair["cpu"] / n,
                         l0, load()))
            runs = {}
            for name, tuned in ((engine, True), (defaults, False)):
                l0 = load()
                r = runs[name] = on_cluster(tmp / "logs", tmp / f"out{k}-{len(runs)}.parquet", first, tuned)
                done = r["res"].processed
                rows.append((f"LocalCluster, 2 workers, {name} (start-up {r['start_s']:.1f} s not included)", done,
                             r["res"].seconds, (r["worker_cpu"] + r["client_cpu"]) / done, l0, load()))
            reps.append({"serial": serial, "pair": pair, "runs": runs, "rows": rows})
        for w, threads in reps[0]["runs"][engine]["blas"].items():
            print(f"BLAS threads, worker {w}: {threads}")

    print()
    print("| run | logs | wall (s) | logs/s | speedup | CPU per log (s) | load before, after |")
    print("|---|---|---|---|---|---|---|")
    for k, rep in enumerate(reps):
        base = n / rep["serial"]["wall"]
        tag = f"repeat {k + 1}: " if len(reps) > 1 else ""
        for name, m, wall, cpu, la, lb in rep["rows"]:
            print(f"| {tag}{name} | {m} | {wall:.1f} | {m / wall:.3f} | {m / wall / base:.2f}x | {cpu:.3f} | "
                  f"{la}, {lb} |")
    print("\nspeedup target: 1.7x on 2 cores (the LocalCluster rows against the serial row of the same repeat)")
    for k, rep in enumerate(reps):
        serial, pair = rep["serial"], rep["pair"]
        tag = f"repeat {k + 1}: " if len(reps) > 1 else ""
        per_serial = serial["cpu"] / n
        print(f"{tag}the machine's own ceiling for 2 processes: {serial['wall'] / pair['wall']:.2f}x wall clock; "
              f"CPU per log {pair['cpu'] / n:.3f} s against {per_serial:.3f} s alone "
              f"({100 * (pair['cpu'] / serial['cpu'] - 1):+.0f} %)")
        for name, r in rep["runs"].items():
            done = r["res"].processed
            per = (r["worker_cpu"] + r["client_cpu"]) / done
            print(f"{tag}CPU per log, {name}: {per:.3f} s = task threads {r['task_cpu'] / done:.3f} s + the "
                  f"workers' other threads {(r['worker_cpu'] - r['task_cpu']) / done:.3f} s + this process (client, "
                  f"scheduler) {r['client_cpu'] / done:.3f} s; on 2 otherwise idle cores at most "
                  f"{2 * per_serial / per:.2f}x")
            print(f"{tag}{name}: {serial['wall'] / r['res'].seconds / (serial['wall'] / pair['wall']):.2f} of the two "
                  f"plain processes' speedup; fixed part {1e3 * r['head_s']:.0f} ms to the first task's start + "
                  f"{1e3 * r['tail_s']:.0f} ms from the last task's end = "
                  f"{100 * (r['head_s'] + r['tail_s']) / r['res'].seconds:.1f} % of the run")
    if len(reps) > 1:
        print(f"\nspread over {len(reps)} repeats (each against the serial run of its own repeat):")
        for name in (pair_name, engine, defaults):
            got = sorted(rep["serial"]["wall"] / (rep["pair"]["wall"] if name == pair_name else
                                                  rep["runs"][name]["res"].seconds) for rep in reps)
            print(f"  {name}: best {got[-1]:.2f}x, median {float(np.median(got)):.2f}x, worst {got[0]:.2f}x "
                  f"({', '.join(f'{g:.2f}x' for g in got)}); 1.7x or more in {sum(g >= 1.7 for g in got)} of "
                  f"{len(got)}")
        share = sorted(rep["pair"]["wall"] / rep["runs"][engine]["res"].seconds for rep in reps)
        print(f"  {engine}, as a share of the two plain processes' speedup in the same repeat: median "
              f"{float(np.median(share)):.2f} ({share[0]:.2f}-{share[-1]:.2f})")

    parts = {k: [v for rep in reps for v in rep["serial"]["parts"][k]] for k in reps[0]["serial"]["parts"]}
    per = {k: float(np.mean(v)) for k, v in parts.items()}
    total = sum(per.values())
    print("\nper-log cost (serial, mean wall time of each stage, the rows' read_s, calibrate_s, report_s):")
    for k, v in per.items():
        print(f"  {k:9s} {v:.3f} s ({100 * v / total:.0f} %)")
    rates = [rep["runs"][engine]["res"].processed / rep["runs"][engine]["res"].seconds for rep in reps]
    per_worker_hour = 3600.0 * float(np.median(rates)) / 2
    print(f"\nthroughput: {per_worker_hour:.0f} logs per worker-hour (engine's cluster rate / 2 workers"
          f"{', median of the repeats' if len(reps) > 1 else ''})")
    for k in (10 ** 4, 10 ** 6):
        print(f"  {k:>9,d} logs: {k / per_worker_hour:,.1f} worker-hours "
              f"({k / per_worker_hour / 2:,.1f} h on these 2 workers)")
    cpu = float(np.median([(rep["runs"][engine]["worker_cpu"] + rep["runs"][engine]["client_cpu"])
                           / rep["runs"][engine]["res"].processed for rep in reps]))
    print(f"  CPU-bound (a worker with a core of its own, from the engine's CPU per log): {3600.0 / cpu:.0f} logs per "
          f"worker-hour; 10^6 logs: {1e6 / (3600.0 / cpu):,.1f} worker-hours")
    return 0


if __name__ == "__main__":
    sys.exit(main())
