"""Reader speed: ecompass's readers beside pandas, polars and pyarrow, and beside each log format's library.

A script, not a test: ``python bench/readers.py [--rows N] [--repeats R]``
(``make bench-readers``). Every figure is the best of R runs, and each row
pairs ecompass with its reference measured in the same run, as a ratio;
the two take turns in every round, so a changing load on a shared machine
does not favour either.

* CSV: a generated file of N rows (``t,ax,ay,az,mx,my,mz``, 6 decimals, as
  the shared recordings are written); ecompass's ``io.read`` against the
  fastest of pandas (C engine), polars and pyarrow reading all columns as
  float.
* ``.npy`` and Parquet copies of the same data, against ``np.load`` and
  ``pyarrow.parquet.read_table``.
* ULog (the shared PX4 sample) against ``pyulog.ULog`` loading the topics
  the reader uses; ROS1 bag (the shared one) against ``rosbags`` reading and
  deserialising the two topics; DataFlash (the PX4 sample written as an
  ArduPilot log) against ``pymavlink`` indexing the log and decoding the
  ``MAG`` and ``IMU`` messages.

``bench/speed.py`` may import :func:`csv_table` and :func:`log_table`.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "tests"))
DATA = Path(os.environ.get("ECOMPASS_SHARED_DATA", ROOT.parent / "shared" / "data"))

from ecompass import io  # noqa: E402


def best(fn, repeats: int) -> float:
    """Best wall time of ``repeats`` calls, seconds."""
    return side_by_side({"x": fn}, repeats)["x"]


def side_by_side(fns: dict, repeats: int) -> dict:
    """Best wall time of each function, seconds, the functions taking turns in every round.

    Taking turns keeps a shared machine's changing load from favouring one side.
    """
    out = {k: float("inf") for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            out[k] = min(out[k], time.perf_counter() - t0)
    return out


def make_csv(path: str, n: int, seed: int = 0) -> np.ndarray:
    """Write an N-row ``t,ax,ay,az,mx,my,mz`` CSV with 6 decimals; returns the array written."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    a = rng.normal(0, 0.3, (n, 3)) + [0, 0, 1]
    m = rng.normal(0, 0.2, (n, 3)) + [0.2, 0, 0.4]
    arr = np.column_stack([t, a, m])
    import pyarrow as pa
    import pyarrow.csv as pcsv

    # Formatting 1e6 rows with numpy's savetxt takes seconds; pyarrow writes the same text faster.
    table = pa.table({c: pa.array(np.round(arr[:, j], 6)) for j, c in enumerate(["t", "ax", "ay", "az", "mx", "my", "mz"])})
    pcsv.write_csv(table, path, pcsv.WriteOptions(quoting_style="none"))
    return arr


def _references_csv(path: str) -> dict:
    refs = {}
    try:
        import pandas as pd
        refs["pandas (C engine)"] = lambda: pd.read_csv(path, engine="c", dtype=float)
    except ImportError:
        pass
    try:
        import polars as pl
        refs["polars"] = lambda: pl.read_csv(path, schema_overrides={c: pl.Float64 for c in
                                                                      ["t", "ax", "ay", "az", "mx", "my", "mz"]})
    except ImportError:
        pass
    import pyarrow as pa
    import pyarrow.csv as pcsv
    refs["pyarrow"] = lambda: pcsv.read_csv(path, convert_options=pcsv.ConvertOptions(
        column_types={c: pa.float64() for c in ["t", "ax", "ay", "az", "mx", "my", "mz"]}))
    return refs


def csv_table(n: int, repeats: int, folder: str) -> list[tuple]:
    """Rows ``(what, ecompass s, reference name, reference s, ratio)`` for the CSV, .npy and Parquet readers."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = os.path.join(folder, f"r{n}.csv")
    arr = make_csv(path, n)
    rows = []
    fns = {"ours": lambda: io.read(path),
           "chunked": lambda: sum(len(c) for c in io.iter_chunks(path, rows=100_000)), **_references_csv(path)}
    got = side_by_side(fns, repeats)
    ours, chunked = got.pop("ours"), got.pop("chunked")
    fastest = min(got, key=got.get)
    for k, v in got.items():
        rows.append((f"CSV {n} rows", ours, k + (" (fastest)" if k == fastest else ""), v, ours / v))
    rows.append((f"CSV {n} rows, iter_chunks(rows=1e5)", chunked, fastest, got[fastest], chunked / got[fastest]))
    npy = os.path.join(folder, f"r{n}.npy")
    np.save(npy, arr)
    # + 0.0: touch the data, as a reader must.
    got = side_by_side({"ours": lambda: io.read(npy), "ref": lambda: np.load(npy) + 0.0}, repeats)
    rows.append((f".npy {n} rows", got["ours"], "np.load", got["ref"], got["ours"] / got["ref"]))
    pqf = os.path.join(folder, f"r{n}.parquet")
    pq.write_table(pa.table({c: arr[:, j] for j, c in enumerate(["t", "ax", "ay", "az", "mx", "my", "mz"])}), pqf)
    got = side_by_side({"ours": lambda: io.read(pqf),
                        "ref": lambda: [c.to_numpy() for c in pq.read_table(pqf).columns]}, repeats)
    rows.append((f"Parquet {n} rows", got["ours"], "pyarrow read_table + to_numpy", got["ref"],
                 got["ours"] / got["ref"]))
    return rows


def _dataflash_copy(folder: str) -> str | None:
    """The PX4 sample's sensor_combined written as an ArduPilot DataFlash log (as in the tests)."""
    try:
        import pyulog  # noqa: F401
        from dataflash_writer import px4_sample_as_dataflash
    except ImportError:
        return None
    w = px4_sample_as_dataflash(DATA / "px4/sample.ulg")[0]
    return w.save(os.path.join(folder, "px4like.bin"))


def log_table(repeats: int, folder: str) -> list[tuple]:
    """Rows for the ULog, ROS1 bag and DataFlash readers against their libraries."""
    rows = []
    ulg = DATA / "px4/sample.ulg"
    if ulg.exists():
        from pyulog import ULog

        from ecompass.io.ulog import MAG_TOPICS
        topics = list(MAG_TOPICS) + ["sensor_accel", "sensor_gyro"]
        got = side_by_side({"ours": lambda: io.read(str(ulg)), "ref": lambda: ULog(
            str(ulg), message_name_filter_list=topics, disable_str_exceptions=True)}, repeats)
        ours, ref = got["ours"], got["ref"]
        rows.append(("ULog (PX4 sample, 4 MB)", ours, "pyulog.ULog, same topics", ref, ours / ref))
    bag = DATA / "ros1/phidgets_imu_upside_down.bag"
    if bag.exists():
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        def rosbags_only():
            with AnyReader([bag], default_typestore=get_typestore(Stores.LATEST)) as r:
                conns = [c for c in r.connections if c.topic in ("/imu/data_raw", "/imu/mag")]
                for c, _, raw in r.messages(connections=conns):
                    r.deserialize(raw, c.msgtype)

        got = side_by_side({"ours": lambda: io.read(str(bag)), "ref": rosbags_only}, repeats)
        ours, ref = got["ours"], got["ref"]
        rows.append(("ROS1 bag (imu_tools sample)", ours, "rosbags: read + deserialise 2 topics", ref, ours / ref))
    df = _dataflash_copy(folder) if ulg.exists() else None
    if df:
        from pymavlink import DFReader

        def pymavlink_only():
            r = DFReader.DFReader_binary(df, zero_time_base=True)
            while r.recv_match(type=["MAG", "IMU"]) is not None:
                pass

        got = side_by_side({"ours": lambda: io.read(df), "ref": pymavlink_only}, repeats)
        ours, ref = got["ours"], got["ref"]
        rows.append(("DataFlash (PX4 sample as .bin)", ours, "pymavlink: index + decode MAG, IMU", ref, ours / ref))
    return rows


def print_table(rows) -> None:
    print("| what | ecompass | reference | reference time | ratio |")
    print("|---|---|---|---|---|")
    for what, ours, ref_name, ref, ratio in rows:
        print(f"| {what} | {ours * 1e3:.1f} ms | {ref_name} | {ref * 1e3:.1f} ms | {ratio:.2f}x |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    print(f"# readers, {platform.node()} ({os.cpu_count()} cores), {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, "
          f"best of {args.repeats}")
    with tempfile.TemporaryDirectory() as folder:
        print_table(csv_table(args.rows, args.repeats, folder) + log_table(args.repeats, folder))


if __name__ == "__main__":
    main()
