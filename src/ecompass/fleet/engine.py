"""Run the health check over a fleet of logs on Dask.

``dask.distributed`` does the scheduling: a :class:`~distributed.LocalCluster`
with one single-threaded worker process per core by default, or an existing
cluster (``scheduler="tcp://HOST:PORT"``). Each log is two tasks: its content
hash, then (unless the hash is already in the output and ``force`` is off) its
health rows. Rows are written as Parquet partitions as the tasks complete; a
task that fails, or a worker that dies, becomes the log's row with the error.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone

from ..errors import UserError
from . import store
from .discover import find_logs


@dataclass
class FleetRun:
    """What a fleet run did.

    Attributes
    ----------
    logs : int
        Logs found.
    already : int
        Logs whose content hash was already in the output.
    skipped : int
        Of those, the logs not checked again (all of them unless ``force``).
    processed : int
        Logs checked in this run.
    rows : int
        Rows written.
    verdicts : dict
        Rows per verdict.
    files : list of str
        Partitions written.
    seconds : float
        Wall time of the run, s.
    cluster : str
        What ran it.
    """

    logs: int = 0
    already: int = 0
    skipped: int = 0
    processed: int = 0
    rows: int = 0
    verdicts: dict = field(default_factory=dict)
    files: list = field(default_factory=list)
    seconds: float = 0.0
    cluster: str = ""

    def lines(self) -> list:
        v = ", ".join(f"{k} {self.verdicts.get(k, 0)}" for k in ("ok", "warn", "fail", "unreadable"))
        rate = self.processed / self.seconds if self.seconds > 0 else float("nan")
        return [f"fleet: {self.logs} logs found, {self.already} already in the output (same content hash; "
                f"--force redoes them), {self.processed} checked on {self.cluster}",
                f"rows: {self.rows} ({v}); {self.seconds:.1f} s, {rate:.2f} logs/s; {len(self.files)} partitions written"]


#: Dask settings of the local cluster's workers, measured with ``bench/fleet.py`` (README, fleet throughput):
#: the statistical profiler walks the task thread's stack every 10 ms in the worker's event loop (CPU and the
#: GIL taken from the task), and ``MALLOC_TRIM_THRESHOLD_`` (set by the nanny to return memory to the OS early)
#: turns the fits' short-lived arrays into page faults. A task here is one small log: neither is needed.
#: An existing cluster (``--scheduler``) keeps its own settings.
LOCAL_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,   # None unsets it
}


def task(path: str, digest: str, model: str) -> list:
    """One log's rows, stamped with the time they were made (runs on a worker)."""
    from .health import log_health

    rows = log_health(path, digest, model=model)
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    for r in rows:
        r["processed_utc"] = stamp
    return rows


def hash_task(path: str) -> str:
    from .health import file_hash

    try:
        return file_hash(path)
    except OSError:
        return ""


def _client(scheduler: str | None, workers: int | None):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise UserError("ecompass fleet needs dask.distributed; pip install 'ecompass[fleet]'") from None
    if scheduler:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as e:
            raise UserError(f"--scheduler {scheduler}: cannot connect ({e}); start it with 'dask scheduler' "
                            "and at least one 'dask worker' (or leave --scheduler out for a local cluster)") from None
        n = len(client.scheduler_info().get("workers", {}))
        return client, None, f"the cluster at {scheduler} ({n} workers)"
    n = workers or os.cpu_count() or 1
    if n < 1:
        raise UserError(f"--workers {workers}: give at least 1")
    # One single-threaded process per core: the fits are numpy/scipy code that holds the GIL in places,
    # and one BLAS thread per process avoids oversubscribing the cores (the nanny sets OMP_NUM_THREADS=1).
    import logging

    import dask

    # silence_logs: the workers' shutdown notices are not the user's business; errors still show.
    # The scheduler's HTTP server (health and metrics routes; no dashboard here) would try port 8787 and warn
    # when it is taken: a free port on 127.0.0.1 instead.
    with dask.config.set(LOCAL_WORKER_CONFIG):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.ERROR)
    return Client(cluster), cluster, f"a local cluster of {n} worker processes"


def run_fleet(paths, out: str, scheduler: str | None = None, workers: int | None = None, force: bool = False,
              model: str = "auto", progress: bool = True, all_formats: bool = False, batch: int = 256,
              flush_s: float = 15.0, stream=None) -> FleetRun:
    """Check every log under ``paths`` and write the rows to ``out``.

    Parameters
    ----------
    paths : list of str
        Files, folders (searched recursively) or globs.
    out : str
        Output folder of Parquet partitions.
    scheduler : str, optional
        ``tcp://HOST:PORT`` of a running Dask scheduler (default: a local cluster).
    workers : int, optional
        Worker processes of the local cluster (default: one per core).
    force : bool
        Redo logs whose content hash is already in the output.
    model : str
        Calibration model for the fresh calibrations.
    progress : bool
        Show a progress bar (logs done, failed, remaining, rate) on ``stream``.
    all_formats : bool
        Also read tables (CSV, ``.npy``, Parquet), not only flight logs.
    batch, flush_s : int, float
        A partition is written every ``batch`` rows or ``flush_s`` seconds.
    stream : file, optional
        Where the progress bar goes (default: stderr).
    """
    from distributed import as_completed

    t0 = time.monotonic()
    logs = find_logs(paths, all_formats=all_formats)
    out_abs = os.path.abspath(out)
    logs = [p for p in logs if not p.startswith(out_abs + os.sep)]
    if os.path.exists(out) and not os.path.isdir(out):
        store.prepare(out)                  # the one-line error for a file in the output's place
    if not logs:
        raise UserError(f"no logs under {' '.join(paths)} (looked for .ulg, .bin, .log, .bag, .mcap; "
                        "--all-formats adds tables)")
    store.prepare(out)
    have = store.done_hashes(out)
    run = FleetRun(logs=len(logs))
    client, cluster, run.cluster = _client(scheduler, workers)
    writer = store.PartitionWriter(out, batch=batch, flush_s=flush_s)
    bar = None
    redone = set()
    try:
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(logs), unit="log", file=stream or sys.stderr, dynamic_ncols=True)
            bar.set_postfix_str(f"checked 0, unreadable 0, skipped 0, remaining {len(logs)}")
        hashes = client.map(hash_task, logs, pure=False)
        path_of = {f.key: p for f, p in zip(hashes, logs)}
        meta = {}
        pending = as_completed(hashes)
        failed = 0
        for fut in pending:
            if fut.key in path_of:                          # a hash is back
                p = path_of.pop(fut.key)
                try:
                    digest = fut.result()
                except Exception as e:
                    digest = ""
                    writer.add([_failed_row(p, "", e)])
                    failed += 1
                    run.processed += 1
                    _tick(bar, failed, run)
                    continue
                run.already += bool(digest and digest in have)
                if digest and digest in have and not force:
                    run.skipped += 1
                    _tick(bar, failed, run)
                    continue
                if digest in have:
                    redone.add(digest)
                h = client.submit(task, p, digest, model, pure=False)
                meta[h.key] = (p, digest)
                pending.add(h)
                continue
            try:
                rows = fut.result()
            except Exception as e:              # the task or its worker died: the log's row says so
                rows = [_failed_row(*meta.get(fut.key, ("?", "")), e)]
            run.processed += 1
            for r in rows:
                run.verdicts[r.get("verdict", "unreadable")] = run.verdicts.get(r.get("verdict", "unreadable"), 0) + 1
            failed += any(r.get("verdict") == "unreadable" for r in rows)
            run.rows += len(rows)
            writer.add(rows)
            _tick(bar, failed, run)
        writer.flush()
        if redone:
            store.drop_hashes(out, redone, writer.files)
    finally:
        writer.flush()
        if bar is not None:
            bar.close()
        client.close()
        if cluster is not None:
            cluster.close()
    run.files = writer.files
    run.seconds = time.monotonic() - t0
    return run


def _tick(bar, failed, run) -> None:
    if bar is None:
        return
    bar.update(1)
    bar.set_postfix_str(f"checked {run.processed}, unreadable {failed}, skipped {run.skipped}, "
                        f"remaining {bar.total - bar.n}", refresh=False)


def _failed_row(path: str, digest: str, e: BaseException) -> dict:
    from .health import _format, base_row

    msg = f"{path}: the task failed on its worker ({type(e).__name__}: {str(e).strip()[:200]})"
    return dict(base_row(path, digest, _format(path) if os.path.exists(path) else "unknown"),
                verdict="unreadable", reasons=[msg], error=msg,
                processed_utc=datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ"))
