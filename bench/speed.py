"""Speed benchmark: every figure beside its reference, measured in the same run, as a ratio.

A script, not a test (``make bench-speed`` or ``python bench/speed.py``).
Times are the best of ``--repeat`` runs. The machine is shared, so only the
ratios mean much: each reference runs right beside the figure it is
compared with, on the same data.

Rows (N = samples or rows):

* ``heading_deg`` and heading + roll + pitch (``attitude_deg``) against one
  ``np.arctan2`` pass over N values (target: >= 0.3 and >= 0.15 of its rate);
* ``apply_calibration`` against one ``(N, 3) @ (3, 3)`` product (>= 0.5);
* the heading CSV writer against polars ``write_csv`` at the same 4 decimals
  (time ratio <= 1.2), and the Parquet writer;
* ``ecompass heading`` end to end (a fresh process, 10^6 rows) against the
  fastest read (pandas, polars, pyarrow) plus the fastest write (ecompass's
  writer, polars) of the same data, the command's nine output columns
  (<= 2); and, as the table had it before, of four heading columns;
* start-up: ``ecompass --help`` and ``ecompass inspect`` on a small file
  (<= 0.15 s) beside ``python -c "import numpy"``;
* the default ``auto`` fit at each N, its growth as a log-log slope, and
  magcc's LM at 10^6 in the same run (<= 0.5);
* ``--only scale``: ``ecompass heading`` (chunked, :mod:`ecompass.stream`) and
  ``ecompass calibrate`` (chunked past 256 MB, :mod:`ecompass.calibrate_stream`)
  on generated 10^6- and ``--scale``-row logs (``--scale-formats``, default CSV
  and Parquet; 10^8 rows is 7 GB of CSV), each with its peak RSS, wall and CPU
  time, and its time per row against the same command's at 10^6.

Output: Markdown on stdout and in ``build/bench/speed.md``.
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from ecompass.apply import apply_calibration  # noqa: E402
from ecompass.heading import attitude_deg, heading_deg  # noqa: E402

FIELD = 0.5
INCLINATION = 60.0


def best(fn, repeat: int) -> float:
    """Best wall time of ``repeat`` calls, seconds."""
    t = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
    return t


def best_cpu(fn, repeat: int) -> tuple[float, float]:
    """Best wall time and best CPU time (this process) of ``repeat`` calls, seconds."""
    t = c = float("inf")
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        t, c = min(t, time.perf_counter() - t0), min(c, time.process_time() - c0)
    return t, c


def best_child(fn, repeat: int) -> tuple[float, float]:
    """Best wall time and best CPU time (user + system) of ``repeat`` calls of ``fn``, which runs
    one child process, seconds. Under load the CPU time is what the command costs on an idle core."""
    t = c = float("inf")
    for _ in range(repeat):
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        fn()
        t = min(t, time.perf_counter() - t0)
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        c = min(c, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime))
    return t, c


def _one_blas_thread():
    from ecompass.blas import _limit
    return _limit()


def rate(n, t):
    return f"{n / t / 1e6:.1f} M/s"


def sizes_arg(s: str) -> list:
    return [int(float(x)) for x in s.split(",")]


def synthetic(n: int, seed: int = 1):
    """Body-frame down (g) and raw field (Gauss) on random attitudes, with a distortion."""
    from ecompass.fit import simulate as sim

    rng = np.random.default_rng(seed)
    truth = sim.Truth(np.array([0.08, -0.05, 0.12]), sim.soft_iron(0.05, seed), np.eye(3), FIELD, INCLINATION)
    down, raw, _ = sim.samples(sim.attitudes_sphere(n, rng), truth, rng, 0.002, 0.003, 0.05, (0.05, 1.0))
    return down, raw, truth


# ------------------------------------------------------------------ kernels

def bench_kernels(sizes, repeat):
    rows = []
    for n in sizes:
        down, raw, truth = synthetic(n)
        mag = apply_calibration(raw, truth.offset, truth.matrix)
        y, x = np.ascontiguousarray(mag[:, 1]), np.ascontiguousarray(mag[:, 0])
        r = max(1, min(repeat, int(3e7 // n) or 1))
        t_ref = best(lambda: np.arctan2(y, x), r)
        t_h = best(lambda: heading_deg(down, mag), r)
        t_a = best(lambda: attitude_deg(down, mag, "z-down"), r)
        mt = truth.matrix.T
        # The CLI runs with one BLAS thread (cli/__init__.py): the product is measured so, beside
        # BLAS's default threads (it threads from about 10^5 rows; apply's 4096-row blocks do not).
        t_mm_threads = best(lambda: raw @ mt, r)
        with _one_blas_thread():
            t_mm = best(lambda: raw @ mt, r)
            t_ap = best(lambda: apply_calibration(raw, truth.offset, truth.matrix), r)
        rows += [
            (f"`heading_deg`, N={n:.0e}", rate(n, t_h), f"one np.arctan2 pass {rate(n, t_ref)}",
             f"{t_ref / t_h:.2f}× its rate (target ≥ 0.3)"),
            (f"heading+roll+pitch (`attitude_deg`), N={n:.0e}", rate(n, t_a), f"np.arctan2 {rate(n, t_ref)}",
             f"{t_ref / t_a:.2f}× (target ≥ 0.15)"),
            (f"`apply_calibration`, N={n:.0e}", rate(n, t_ap),
             f"one 3×3 matmul pass {rate(n, t_mm)} (1 BLAS thread; {rate(n, t_mm_threads)} with BLAS's threads)",
             f"{t_mm / t_ap:.2f}× (target ≥ 0.5; {t_mm_threads / t_ap:.2f}× against BLAS's threads)"),
        ]
    return rows


# ------------------------------------------------------------------ writer

def heading_columns(n: int, seed: int = 2) -> dict:
    rng = np.random.default_rng(seed)
    return {"t": np.arange(n) * 0.01, "roll_deg": rng.uniform(-180, 180, n),
            "pitch_deg": rng.uniform(-90, 90, n), "heading_deg": rng.uniform(0, 360, n)}


def bench_writer(sizes, repeat, tmp):
    from ecompass.write_columns import write_table
    rows = []
    try:
        import polars as pl
    except ImportError:
        pl = None
    for n in sizes:
        if n > 10_000_000:
            continue
        cols = heading_columns(n)
        out = os.path.join(tmp, "h.csv")
        r = max(1, min(repeat, int(1e7 // n) or 1))
        t_ours = best(lambda: write_table(out, cols), r)
        t_pq = best(lambda: write_table(os.path.join(tmp, "h.parquet"), cols), r)
        if pl is not None:
            df = pl.DataFrame(cols)
            t_pl = best(lambda: df.write_csv(os.path.join(tmp, "p.csv"), float_precision=4), r)
            ref, ratio = f"polars write_csv {t_pl:.3f} s", f"{t_ours / t_pl:.2f}× its time (target ≤ 1.2)"
        else:
            ref, ratio = "polars not installed", "—"
        rows.append((f"heading CSV writer, {n:.0e} rows", f"{t_ours:.3f} s", ref, ratio))
        rows.append((f"heading Parquet writer, {n:.0e} rows", f"{t_pq:.3f} s", "(typed float64, no formatting)",
                     f"{t_pq / t_ours:.2f}× the CSV writer's time"))
    return rows


# ------------------------------------------------------------------ end to end, start-up

def write_input_csv(path: str, n: int, seed: int = 3) -> None:
    """A t,ax,ay,az,mx,my,mz CSV (specific force in g, field in Gauss), streamed in blocks."""
    from ecompass.write_columns import csv_blocks

    block = 1_000_000
    with open(path, "wb") as f:
        for i in range(0, n, block):
            k = min(block, n - i)
            down, raw, _ = synthetic(k, seed + i)
            cols = {"t": (i + np.arange(k)) * 0.01, "ax": -down[:, 0], "ay": -down[:, 1], "az": -down[:, 2],
                    "mx": raw[:, 0], "my": raw[:, 1], "mz": raw[:, 2]}
            for b in csv_blocks(cols, {k_: 6 for k_ in cols}, header=(i == 0)):
                f.write(b)


def write_input_npy(path: str, n: int, seed: int = 3) -> None:
    """The same rows as :func:`write_input_csv` as an (n, 7) float64 ``.npy``, written in blocks."""
    block = 1_000_000
    arr = np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=(n, 7))
    for i in range(0, n, block):
        k = min(block, n - i)
        down, raw, _ = synthetic(k, seed + i)
        arr[i:i + k] = np.column_stack([(i + np.arange(k)) * 0.01, -down, raw])
    arr.flush()
    del arr


def user_env() -> dict:
    """The environment a user's shell has: bytecode caches allowed (start-up is measured warm)."""
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    return env


def run(args, env=None) -> tuple[float, float, str]:
    """Wall time (s), peak RSS of the child (MB) and stderr of one command."""
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    p = subprocess.run(args, capture_output=True, text=True, env=user_env() if env is None else env)
    t = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if p.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed: {p.stderr.strip()[-500:]}")
    return t, max(r0, r1) / 1024.0, p.stderr


def peak_rss_mb(args) -> float:
    """Peak RSS of one command, MB, measured by /usr/bin/time-like wait4."""
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=user_env())
    _, status, ru = os.wait4(p.pid, 0)
    err = p.stderr.read().decode()
    if status != 0:
        raise RuntimeError(f"{' '.join(args)} failed: {err.strip()[-500:]}")
    return ru.ru_maxrss / 1024.0


def fastest_read(path: str, repeat: int):
    times = {}
    try:
        import pandas as pd
        times["pandas"] = best(lambda: pd.read_csv(path, engine="c"), repeat)
    except ImportError:
        pass
    try:
        import polars as pl
        times["polars"] = best(lambda: pl.read_csv(path), repeat)
    except ImportError:
        pass
    try:
        import pyarrow.csv as pc
        times["pyarrow"] = best(lambda: pc.read_csv(path), repeat)
    except ImportError:
        pass
    return times


def output_columns(path: str) -> dict:
    """The columns of a CSV that ``ecompass heading`` wrote, as float64 arrays."""
    import pyarrow.csv as pc

    t = pc.read_csv(path)
    return {name: np.asarray(t.column(name).to_numpy(), float) for name in t.column_names}


def bench_end_to_end(repeat, tmp, n=1_000_000):
    exe = [sys.executable, "-m", "ecompass"]
    path = os.path.join(tmp, "in.csv")
    write_input_csv(path, n)
    reads = fastest_read(path, repeat)
    rname, t_r = min(reads.items(), key=lambda kv: kv[1]) if reads else ("none", float("nan"))
    out = os.path.join(tmp, "h.csv")
    cmd = exe + ["heading", path, "--accel-convention", "specific-force", "--mag-units", "gauss", "-o", out]
    t_e, c_e = best_child(lambda: run(cmd), repeat)
    from ecompass.io import text_table

    # The command, a fresh process without polars, parses with pyarrow on PARSE_THREADS threads.
    threads = text_table.PARSE_THREADS if os.path.getsize(path) > text_table.THREAD_BLOCK_BYTES else 1
    threads = f"its CSV parsed by pyarrow on {threads} thread{'s' if threads > 1 else ''}"
    from ecompass.write_columns import write_table

    rows = []
    # The write of the same data: the command's own output columns (all nine), and, as before
    # this reference was made the same data, four heading columns.
    for what, cols, prec in (("its 9 output columns", output_columns(out), {"mag_disturbed": 0}),
                             ("4 heading columns", heading_columns(n), None)):
        writes = {"ecompass writer": best(lambda: write_table(os.path.join(tmp, "p.csv"), cols, prec), repeat)}
        try:
            import polars as pl
            df = pl.DataFrame(cols)
            writes["polars write_csv"] = best(lambda: df.write_csv(os.path.join(tmp, "p.csv"),
                                                                   float_precision=4), repeat)
        except ImportError:
            pass
        wname, t_w = min(writes.items(), key=lambda kv: kv[1])
        lib = {k: v for k, v in writes.items() if k != "ecompass writer"}
        lib_note = "".join(f"; with {k} {v:.2f} s: {t_e / (t_r + v):.2f}×" for k, v in lib.items())
        rows.append((f"`ecompass heading`, {n:.0e} rows (process; {threads}), against a write of {what}",
                     f"{t_e:.2f} s (CPU {c_e:.2f} s)",
                     f"fastest read ({rname}) {t_r:.2f} s + fastest write ({wname}) {t_w:.2f} s = "
                     f"{t_r + t_w:.2f} s", f"{t_e / (t_r + t_w):.2f}× (target ≤ 2){lib_note}"))
    if reads:
        from ecompass import io
        t_io = best(lambda: io.read(path), repeat)
        eng = text_table.engine(os.path.getsize(path))
        how = "polars, loaded here" if eng == "polars" else threads.removeprefix("its CSV parsed by ")
        rows.append((f"`io.read` CSV, {n:.0e} rows ({how})", f"{t_io:.2f} s",
                     ", ".join(f"{k} {v:.2f} s" for k, v in reads.items()), f"{t_io / t_r:.2f}× the fastest"))
    small = os.path.join(tmp, "small.csv")
    write_input_csv(small, 2000)
    t_np, c_np = best_child(lambda: run([sys.executable, "-c", "import numpy"]), repeat)
    # The floor of a command that reads a CSV: the interpreter, numpy and pyarrow's CSV reader.
    t_pa, c_pa = best_child(lambda: run([sys.executable, "-c", "import numpy, pyarrow.csv"]), repeat)
    t_help, c_help = best_child(lambda: run(exe + ["--help"]), repeat)
    t_insp, c_insp = best_child(lambda: run(exe + ["inspect", small]), repeat)
    rows += [("`ecompass --help`", f"{t_help:.3f} s (CPU {c_help:.3f} s)",
              f"python -c 'import numpy' {t_np:.3f} s (CPU {c_np:.3f} s)",
              f"{t_help / t_np:.2f}× (target ≤ 0.15 s)"),
             ("`ecompass inspect` 2000-row CSV", f"{t_insp:.3f} s (CPU {c_insp:.3f} s)",
              f"python -c 'import numpy, pyarrow.csv' {t_pa:.3f} s (CPU {c_pa:.3f} s)",
              f"{t_insp / t_pa:.2f}× that import (target ≤ 0.15 s)")]
    return rows


# ------------------------------------------------------------------ fit

def bench_fit(sizes, repeat):
    from ecompass.fit import fit_calibration
    rows, pts = [], []
    for n in sizes:
        down, raw, _ = synthetic(n, 7)
        r = 1 if n >= 1_000_000 else repeat
        # The fit runs on one thread (one BLAS thread): its CPU time is what it costs on an idle core.
        t, cpu = best_cpu(lambda: fit_calibration(down, raw), r)
        pts.append((n, t, cpu))
        ref, ratio = "", ""
        if n == 1_000_000:
            try:
                from magcc.magcc import calibrate_lm
                t_m = best(lambda: calibrate_lm(raw, FIELD), 1)
                ref, ratio = f"magcc LM {t_m:.2f} s", f"{t / t_m:.2f}× its time (target ≤ 0.5)"
            except ImportError:
                ref, ratio = "magcc not installed", "—"
        elif n == 10_000:
            ref, ratio = "a live refit needs 0.1 s", f"{t / 0.1:.2f}× in wall time, {cpu / 0.1:.2f}× in CPU time (target ≤ 1)"
        rows.append((f"default `auto` fit, N={n:.0e}", f"{t:.3f} s (CPU {cpu:.3f} s)", ref, ratio))
    if len(pts) >= 2:
        # Of the wall and of the CPU time: on a shared machine the CPU time's slope is the steadier.
        x = np.log10([p[0] for p in pts])
        slopes = []
        for k in (1, 2):
            y = np.log10([p[k] for p in pts])
            slopes.append((float(np.polyfit(x, y, 1)[0]), float((y[-1] - y[-2]) / (x[-1] - x[-2]))))
        (sw, tw), (sc, tc) = slopes
        rows.append(("fit growth with N (log-log slope)",
                     f"wall {sw:.2f} overall, {tw:.2f} over the last decade; CPU {sc:.2f}, {tc:.2f}",
                     "1.00 = linear", "streaming algebraic stage only grows with N"))
    return rows


# ------------------------------------------------------------------ scale

BLOCK = 1_000_000
SENSORS = ("ax", "ay", "az", "mx", "my", "mz")


def scale_rows(seed: int = 3) -> dict:
    """One block of generated rows (specific force in g, field in Gauss), rounded to the CSV's 6 decimals."""
    down, raw, _ = synthetic(BLOCK, seed)
    cols = np.column_stack([-down, raw]).round(6)
    assert np.all(np.abs(cols) < 9.9999995), "a generated value does not fit the fixed-width text"
    return dict(zip(SENSORS, cols.T))


def _fixed_text(v: np.ndarray) -> np.ndarray:
    """``%+.6f`` of values below 10 in magnitude as an (N, 9) byte matrix (vectorised: no printf per value)."""
    a = np.rint(np.abs(v) * 1e6).astype(np.int64)
    out = np.empty((len(v), 9), np.uint8)
    out[:, 0] = np.where(v < 0, ord("-"), ord("+"))
    out[:, 1] = ord("0") + a // 1_000_000
    out[:, 2] = ord(".")
    for j in range(6):
        out[:, 8 - j] = ord("0") + (a // 10 ** j) % 10
    return out


def write_scale_log(path: str, n: int, ext: str) -> None:
    """``n`` rows: one generated block repeated with the time running on (10 ms a row), as CSV, .npy or Parquet.

    The CSV is fixed-width (``t`` as ``%09.2f``, the rest as ``%+.6f``): the
    block's sensor text is laid out once and only the time digits change, so
    10^8 rows take minutes to write, not the hour that formatting fresh rows
    takes on this machine. The commands see the same distribution of
    attitudes either way.
    """
    base = scale_rows()
    blocks = [(i, min(BLOCK, n - i)) for i in range(0, n, BLOCK)]
    if ext == "npy":
        arr = np.lib.format.open_memmap(path, mode="w+", dtype=np.float64, shape=(n, 7))
        for i, k in blocks:
            arr[i:i + k] = np.column_stack([(i + np.arange(k)) * 0.01] + [v[:k] for v in base.values()])
        arr.flush()
        del arr
        return
    if ext == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        with pq.ParquetWriter(path, pa.schema([(c, pa.float64()) for c in ["t", *base]])) as w:
            for i, k in blocks:
                w.write_table(pa.table({"t": (i + np.arange(k)) * 0.01, **{c: v[:k] for c, v in base.items()}}))
        return
    assert n <= 10 ** 8, "the fixed-width time column holds up to 10^8 rows"
    line = np.empty((BLOCK, 70), np.uint8)
    line[:, 9::10] = ord(",")
    line[:, 69] = ord("\n")
    line[:, 6] = ord(".")
    for j, c in enumerate(SENSORS):
        line[:, 10 + 10 * j:19 + 10 * j] = _fixed_text(base[c])
    with open(path, "wb") as f:
        f.write(b"t," + ",".join(SENSORS).encode() + b"\n")
        for i, k in blocks:
            h = i + np.arange(k, dtype=np.int64)          # hundredths of a second
            part = line[:k]
            for j, pos in enumerate((8, 7, 5, 4, 3, 2, 1, 0)):
                part[:, pos] = ord("0") + (h // 10 ** j) % 10
            f.write(part.tobytes())


def bench_scale(n, tmp, keep=None, formats=("csv", "parquet")):
    """``heading`` and ``calibrate`` (both chunked past a size) on generated logs of 10^6 and ``n`` rows.

    Each command is a fresh process; its peak RSS and CPU time are its own
    (``wait4``); the rate is rows over wall time, and the last column is the
    rate at ``n`` over the same command's at 10^6 on the same format, in wall
    and in CPU time (1.0 = the same rate per sample; on a loaded machine the
    CPU-time ratio is the steadier one). Generated files go to ``keep``
    (reused) or a temporary folder; each is removed after its runs.
    """
    from ecompass.calibrate_stream import wants_chunks

    exe = [sys.executable, "-m", "ecompass"]
    conv = ["--accel-convention", "specific-force", "--mag-units", "gauss"]
    rows = []
    for ext in formats:
        at_1e6 = {}
        for size in sorted({1_000_000, n}):
            src = os.path.join(keep or tmp, f"scale_{size}.{ext}")
            if not os.path.exists(src):
                t0 = time.perf_counter()
                write_scale_log(src, size, ext)
                print(f"generated {src} ({os.path.getsize(src) / 1e9:.2f} GB) in {time.perf_counter() - t0:.0f} s",
                      file=sys.stderr)
            gb = os.path.getsize(src) / 1e9
            for what in ("calibrate", "heading"):
                out = os.path.join(tmp, "h.csv" if what == "heading" else "cal.json")
                cmd = exe + [what, src, *conv, "-o", out]
                t0 = time.perf_counter()
                try:
                    rss, cpu = peak_rss_cpu(cmd)
                except RuntimeError as e:
                    rows.append((f"`ecompass {what}`, {size:.0e}-row {ext}", "failed", str(e)[:200], "—"))
                    continue
                t = time.perf_counter() - t0
                if size == 1_000_000:
                    at_1e6[what] = (t, cpu)
                ratio = "—"
                if size != 1_000_000 and what in at_1e6:
                    t6, c6 = at_1e6[what]
                    ratio = (f"{(1e6 / t6) / (size / t):.2f}× / {(1e6 / c6) / (size / cpu):.2f}× the 10⁶ time per "
                             "row (wall / CPU)")
                path = ("chunked" if wants_chunks(src, None) else "whole file") if what == "calibrate" else "chunked"
                rows.append((f"`ecompass {what}`, {size:.0e}-row {ext} ({gb:.2f} GB; {path})",
                             f"{t:.1f} s wall, {cpu:.1f} s CPU, peak RSS {rss:.0f} MB",
                             f"{rate(size, t)} wall, {rate(size, cpu)} CPU", ratio))
                print(f"{what} {size} {ext}: {t:.1f} s wall, {cpu:.1f} s CPU, {rss:.0f} MB", file=sys.stderr)
            if keep is None:
                os.remove(src)
    return rows


def peak_rss_cpu(args) -> tuple[float, float]:
    """Peak RSS (MB) and CPU time (user + system, s) of one command."""
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=user_env())
    err = p.stderr.read().decode()
    _, status, ru = os.wait4(p.pid, 0)
    if status != 0:
        raise RuntimeError(f"{' '.join(args)} failed: {err.strip()[-500:]}")
    return ru.ru_maxrss / 1024.0, ru.ru_utime + ru.ru_stime


# ------------------------------------------------------------------ table

def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}, "
            f"load average {os.getloadavg()[0]:.1f}, {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC")


def table(rows) -> str:
    out = ["| what | ecompass | reference (same run) | ratio |", "|---|---|---|---|"]
    out += [f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=sizes_arg, default=sizes_arg("1e4,1e5,1e6,1e7"),
                    help="sample counts for kernels, writer and fit (default 1e4,1e5,1e6,1e7)")
    ap.add_argument("--repeat", type=int, default=5, help="best of this many runs (default 5)")
    ap.add_argument("--only", default="kernels,writer,e2e,fit",
                    help="comma list of parts: kernels, writer, e2e, fit, scale")
    ap.add_argument("--scale", type=lambda s: int(float(s)), default=100_000_000,
                    help="samples of the generated log for the scale part (default 1e8)")
    ap.add_argument("--keep", metavar="DIR", help="keep (and reuse) the generated scale logs in DIR")
    ap.add_argument("--scale-formats", default="csv,parquet",
                    help="formats of the generated scale logs: csv, npy, parquet (default csv,parquet)")
    ap.add_argument("--out", default=str(ROOT / "build" / "bench" / "speed.md"))
    args = ap.parse_args(argv)
    parts = args.only.split(",")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        if "kernels" in parts:
            rows += bench_kernels(args.sizes, args.repeat)
        if "writer" in parts:
            rows += bench_writer(args.sizes, args.repeat, tmp)
        if "e2e" in parts:
            rows += bench_end_to_end(args.repeat, tmp)
        if "fit" in parts:
            rows += bench_fit(args.sizes, args.repeat)
        if "scale" in parts:
            rows += bench_scale(args.scale, tmp, args.keep, args.scale_formats.split(","))
    text = f"Measured on {machine()}; best of {args.repeat}.\n\n" + table(rows) + "\n"
    print(text)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
