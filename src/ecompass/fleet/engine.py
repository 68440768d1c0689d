"""Run the health check over a fleet of logs on Dask.

``dask.distributed`` does the scheduling: a :class:`~distributed.LocalCluster`
with one single-threaded worker process per core by default, or an existing
cluster (``scheduler="tcp://HOST:PORT"``). Each log is one task: its content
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
from .discover import biggest_first, find_logs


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


#: Dask settings of the local cluster, measured with ``bench/fleet.py`` (README, fleet throughput). The
#: statistical profiler walks the task thread's stack every 10 ms in the worker's event loop (CPU and the GIL
#: taken from the task), and ``MALLOC_TRIM_THRESHOLD_`` (set by the nanny to return memory to the OS early)
#: turns the fits' short-lived arrays into page faults. The event loops' own polling (a health tick every
#: 20 ms in the scheduler, each nanny and each worker; the memory monitors every 100 ms; the system monitor
#: every 500 ms; work stealing) cost an idle 2-worker cluster 90 ms of CPU per second, 19 ms with these
#: intervals: a task here is one small log, the tasks need no stealing (the scheduler queues them and hands
#: one to each worker that is free), and a second is soon enough to see a stalled loop or a worker's memory.
#: An existing cluster (``--scheduler``) keeps its own settings.
LOCAL_WORKER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,   # None unsets it
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.scheduler.work-stealing": False,
}


#: Results are fetched in batches: after the first task of a batch completes, the client waits up to this long,
#: s, and then fetches the results of every task completed by then with one request to the scheduler and one to
#: each worker that holds some, instead of a request of each kind per log (as ``as_completed(...,
#: with_results=True)`` makes). The wait ends early when every task left has completed, so the end of a run
#: does not wait for it. Rows are still written as they arrive; this is their latency, not a buffer. 1 s, not
#: 0.2 s: a log takes about 0.1 s, so a 0.2 s batch held one or two results and each batch cost its requests
#: (about 7 ms of CPU at load 10; fixed-CPU tasks of 90 ms, alternated: 12.9 -> 9.2 ms of non-task CPU per task).
GATHER_S = 1.0


def task(path: str, model: str, have=None) -> tuple:
    """One log: its content hash, then its rows stamped with the time they were made (runs on a worker).

    Parameters
    ----------
    path : str
        The log.
    model : str
        Calibration model for the fresh calibration.
    have : set of str, optional
        Content hashes already in the output: a log whose hash is one of them is not checked again.

    Returns
    -------
    tuple
        ``(digest, rows)``: the SHA-256 hex digest (``""`` when the file cannot be read, and its rows say
        why), and the rows, or ``None`` for a log skipped by ``have``.
    """
    from .health import file_hash, log_health

    try:
        digest = file_hash(path)
    except OSError:
        digest = ""
    if have and digest in have:
        return digest, None
    rows = log_health(path, digest, model=model)
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    for r in rows:
        r["processed_utc"] = stamp
    return digest, rows


def _client(scheduler: str | None, workers: int | None, client=None):
    if client is not None:
        return client, None, f"the given client's cluster ({len(client.scheduler_info().get('workers', {}))} workers)"
    try:
        from distributed import Client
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
    # 0 is a number the user gave, not a missing one: refused below, not read as one per core.
    n = (os.cpu_count() or 1) if workers is None else workers
    if n < 1:
        raise UserError(f"--workers {workers}: give at least 1")
    cluster, client = local_cluster(n)
    return client, cluster, f"a local cluster of {n} worker processes"


def freeze_heap() -> None:
    """Freeze the worker's heap as it starts out of the garbage collector (run on the local cluster's workers).

    A worker process holds Dask's, numpy's and ecompass's module objects (about 60 000 after importing the
    check); each full collection walked them all, and Dask's per-task state makes full collections come
    about twice as often as in a plain process (one per 30 logs here): measured with ``gc.callbacks`` on
    60 logs (``/tmp`` probe, load 9), the collector took 2.0 ms of a worker's CPU per log, 0.6 ms frozen
    (0.96 ms in one plain process). Only objects alive now are frozen (``gc.collect`` first): the modules
    and the worker itself, nothing that is garbage later.
    """
    import gc

    from . import health  # noqa: F401  (the check's modules, imported before they are frozen)

    gc.collect()
    gc.freeze()


def local_cluster(n: int, tuned: bool = True):
    """The local cluster: ``n`` single-threaded worker processes on 127.0.0.1, and a client of it.

    Parameters
    ----------
    n : int
        Worker processes.
    tuned : bool
        The engine's settings (:data:`LOCAL_WORKER_CONFIG`, :func:`freeze_heap`); ``False``: Dask's defaults
        (for ``bench/fleet.py``'s comparison).

    Returns
    -------
    tuple
        ``(cluster, client)``.
    """
    import logging

    import dask
    from distributed import Client, LocalCluster

    # One single-threaded process per core: the fits are numpy/scipy code that holds the GIL in places,
    # and one BLAS thread per process avoids oversubscribing the cores (the nanny sets OMP_NUM_THREADS=1).
    # silence_logs: the workers' shutdown notices are not the user's business; errors still show.
    # The scheduler's HTTP server (health and metrics routes; no dashboard here) would try port 8787 and warn
    # when it is taken: a free port on 127.0.0.1 instead.
    with dask.config.set(LOCAL_WORKER_CONFIG if tuned else {}):
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.ERROR)
    client = Client(cluster)
    if tuned:
        client.run(freeze_heap)
    return cluster, client


def run_fleet(paths, out: str, scheduler: str | None = None, workers: int | None = None, force: bool = False,
              model: str = "auto", progress: bool = True, all_formats: bool = False, batch: int = 256,
              flush_s: float = 15.0, stream=None, client=None) -> FleetRun:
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
    client : distributed.Client, optional
        A client of a cluster already running (``scheduler`` and ``workers`` are then not used), left open
        afterwards: a notebook's own cluster, or ``bench/fleet.py``'s, whose clock then covers what a user's
        run covers after start-up, with no second client beside it.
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
    own = client is None
    client, cluster, run.cluster = _client(scheduler, workers, client)
    writer = store.PartitionWriter(out, batch=batch, flush_s=flush_s)
    bar = None
    redone = set()
    try:
        if progress:
            from tqdm import tqdm

            bar = tqdm(total=len(logs), unit="log", file=stream or sys.stderr, dynamic_ncols=True)
            bar.set_postfix_str(f"checked 0, unreadable 0, skipped 0, remaining {len(logs)}")
        # A task per log, the hash and the check in one: the set of hashes already written goes to each worker once.
        # (scatter would spread a bare set element by element: in a list it is one value)
        skip = client.scatter([have], broadcast=True, hash=False)[0] if have and not force else None
        # Dask runs the queued tasks in the order they are given: the biggest logs first.
        order = biggest_first(logs)
        futures = client.map(task, order, model=model, have=skip, pure=False)
        path_of = {f.key: p for f, p in zip(futures, order)}
        # A future is let go once its rows are written, not kept to the end.
        pending = as_completed(futures)
        del futures
        failed = 0
        for fut, got in _results(client, pending, GATHER_S):
            p = path_of.pop(fut.key)
            if isinstance(got, BaseException):
                # The task raised, or it was lost with its worker.
                digest = _hash_here(p)
                rows = [_failed_row(p, digest, got)]
            else:
                digest, rows = got
            del fut, got
            if digest and digest in have:
                run.already += 1
                if rows is None:
                    run.skipped += 1
                    _tick(bar, failed, run)
                    continue
                redone.add(digest)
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
        if own:
            client.close()
        if cluster is not None:
            cluster.close()
    run.files = writer.files
    run.seconds = time.monotonic() - t0
    return run


def _results(client, pending, gather_s: float, none_running=None):
    """Each task's future and its result (or its exception) as it completes, the results fetched in batches.

    Parameters
    ----------
    client : distributed.Client
    pending : distributed.as_completed
        The tasks.
    gather_s : float
        After the first task of a batch completes, the results of all the tasks completed within this many
        seconds (or until every task left has completed) are fetched at once, s.
    none_running : threading.Event, optional
        Set once no task is left running (default: :func:`_none_running` of ``pending``).

    Yields
    ------
    tuple
        ``(future, result)``; ``result`` is the exception of a task that raised or was lost with its worker.
    """
    if none_running is None:
        none_running = _none_running(client, pending)
    while not pending.is_empty():
        batch = pending.next_batch(block=True)
        none_running.wait(gather_s)
        batch += pending.next_batch(block=False)
        done = [f for f in batch if f.status == "finished"]
        try:
            got = dict(zip([f.key for f in done], client.gather(done)))
        except Exception:      # a result lost with its worker since it completed: each task on its own below
            got = {}
        for f in batch:
            yield f, got.pop(f.key) if f.key in got else _outcome(f)


def _none_running(client, pending):
    """An event that the client's IO loop sets once no task of ``pending`` is left running.

    The client thread sleeps out a batch's wait on it (up to GATHER_S, s) and wakes once, when the last task
    completes; the IO loop, which handles each completion anyway, checks after each one (``as_completed``
    notifies its asyncio ``condition``; ``pending.futures`` holds the tasks not completed yet). Session 6's
    poll every 20 ms woke this third process on the 2 cores 50 times a second; a wait on ``as_completed``'s
    thread condition (the first try in session 7) woke the client thread at every completion.
    """
    import threading

    event = threading.Event()

    async def watch():
        async with pending.condition:
            await pending.condition.wait_for(lambda: not pending.futures)
        event.set()

    client.loop.add_callback(watch)
    return event


def _outcome(fut):
    """The result of one task, or its exception."""
    try:
        return fut.result()
    except Exception as e:      # the task's own error, KilledWorker, or cancelled (FutureCancelledError)
        return e


def _tick(bar, failed, run) -> None:
    if bar is None:
        return
    # The counts first, then the step that redraws the bar: the other way round, each redraw showed the counts
    # of the log before (at 1 of 2 logs: "checked 0 ... remaining 2").
    bar.set_postfix_str(f"checked {run.processed}, unreadable {failed}, skipped {run.skipped}, "
                        f"remaining {bar.total - bar.n - 1}", refresh=False)
    bar.update(1)


def _hash_here(path: str) -> str:
    """The content hash of a log whose task failed, computed here for that file only (``""`` if unreadable here).

    The task's own hash is lost with its result; with it, the log's row has its identity and a rerun skips
    it as it skips any other row (``--force`` redoes it).
    """
    from .health import file_hash

    try:
        return file_hash(path)
    except OSError:
        return ""


def _failed_row(path: str, digest: str, e: BaseException) -> dict:
    from .health import _format, base_row

    msg = f"{path}: the task failed on its worker ({type(e).__name__}: {str(e).strip()[:200]})"
    return dict(base_row(path, digest, _format(path) if os.path.exists(path) else "unknown"),
                verdict="unreadable", reasons=[msg], error=msg,
                processed_utc=datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ"))
