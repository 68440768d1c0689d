"""The fleet output: a folder of Parquet partitions, written as results complete.

``OUT/part-<time>-<pid>-<n>.parquet``, each with :data:`ecompass.fleet.schema.SCHEMA`.
A partition is written to a temporary file and renamed, so a reader (or a
killed run) never sees half a file. :func:`read_fleet` reads them as one table,
keeping the newest row of each (file, hash, instance) when a log was redone.
"""
from __future__ import annotations

import glob
import io as _io
import os
import time

from ..atomic import write_bytes
from ..errors import UserError
from .schema import SCHEMA, to_table


def _parts(out: str) -> list:
    return sorted(glob.glob(os.path.join(out, "part-*.parquet")))


def prepare(out: str) -> None:
    """Create the output folder (refusing a file in its place)."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise UserError(f"--out {out}: is a file; the fleet output is a folder of Parquet partitions "
                        "(give a new name, for example fleet.parquet)")
    parent = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(parent):
        raise UserError(f"--out {out}: folder {parent} does not exist; create it or choose another --out")
    os.makedirs(out, exist_ok=True)


def _read(path: str):
    import pyarrow.parquet as pq

    try:
        return pq.read_table(path, use_threads=False)  # no Arrow pool: see io/text_table.py
    except Exception as e:  # pyarrow raises ArrowInvalid/OSError for cut or foreign files
        raise UserError(f"{path}: not a readable fleet partition ({str(e).splitlines()[0]}); "
                        "delete it and run again (its logs will be redone)") from None


def done_hashes(out: str) -> set:
    """Content hashes already in the output (any instance)."""
    hashes = set()
    for p in _parts(out):
        t = _read(p)
        if "hash" not in t.column_names:
            raise UserError(f"{p}: has no 'hash' column: not a fleet partition; move it out of {out}")
        hashes.update(h for h in t.column("hash").to_pylist() if h)
    return hashes


class PartitionWriter:
    """Buffers rows and writes a partition every ``batch`` rows or ``flush_s`` seconds."""

    def __init__(self, out: str, batch: int = 64, flush_s: float = 5.0):
        self.out, self.batch, self.flush_s = out, batch, flush_s
        self.rows, self.files, self.n = [], [], 0
        self.last = time.monotonic()
        self.stamp = time.strftime("%Y%m%dT%H%M%S", time.gmtime())

    def add(self, rows: list) -> None:
        if self.n == 0 and not self.rows:
            # The first rows: import the Parquet writer now (about 60 ms of CPU, more on a busy disk), while the
            # workers check the next logs, not at the first partition: in a run shorter than flush_s, that one
            # is written after the last log, where the import added to the run's time. Not before the tasks
            # start either: the import holds the GIL that this process's scheduler needs to send them out.
            import pyarrow.parquet  # noqa: F401
        self.rows += rows
        if len(self.rows) >= self.batch or time.monotonic() - self.last >= self.flush_s:
            self.flush()

    def flush(self) -> None:
        if not self.rows:
            return
        import pyarrow.parquet as pq

        buf = _io.BytesIO()
        pq.write_table(to_table(self.rows), buf)
        path = os.path.join(self.out, f"part-{self.stamp}-{os.getpid()}-{self.n:05d}.parquet")
        write_bytes(path, buf.getvalue())
        self.files.append(path)
        self.n += 1
        self.rows = []
        self.last = time.monotonic()


def drop_hashes(out: str, hashes: set, keep: list) -> None:
    """Remove rows of ``hashes`` from the partitions not in ``keep`` (after ``--force`` redid them)."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    keep = {os.path.abspath(k) for k in keep}
    for p in _parts(out):
        if os.path.abspath(p) in keep:
            continue
        t = _read(p)
        mask = pc.is_in(t.column("hash"), value_set=__import__("pyarrow").array(sorted(hashes)))
        if not pc.any(mask).as_py():
            continue
        rest = t.filter(pc.invert(mask))
        if rest.num_rows == 0:
            os.remove(p)
        else:
            buf = _io.BytesIO()
            pq.write_table(rest, buf)
            write_bytes(p, buf.getvalue())


def _conform(t, path: str):
    """A partition in :data:`SCHEMA`: columns an older ecompass did not write are null."""
    import pyarrow as pa

    if "hash" not in t.column_names:
        raise UserError(f"{path}: has no 'hash' column: not a fleet partition; move it out of the output folder")
    cols = [t.column(f.name) if f.name in t.column_names else pa.nulls(t.num_rows, f.type) for f in SCHEMA]
    return pa.Table.from_arrays([c.cast(f.type) for c, f in zip(cols, SCHEMA)], schema=SCHEMA)


def read_fleet(out: str):
    """All partitions as one pyarrow Table (the newest row per file, content hash and instance)."""
    import pyarrow as pa

    parts = _parts(out)
    if not parts:
        raise UserError(f"{out}: no fleet partitions (part-*.parquet); run ecompass fleet ... --out {out} first")
    t = pa.concat_tables([_conform(_read(p), p) for p in parts])
    rows = t.to_pylist()
    newest = {}
    for r in rows:
        key = (r["file"], r["hash"], r["instance"])
        if key not in newest or (r["processed_utc"] or "") >= (newest[key]["processed_utc"] or ""):
            newest[key] = r
    return pa.Table.from_pylist(sorted(newest.values(), key=lambda r: (r["file"], r["instance"] or 0)),
                                schema=SCHEMA)
