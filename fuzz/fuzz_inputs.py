"""Coverage-guided fuzzing (atheris) of the readers and the calibration loader: ``make fuzz``.

    python fuzz/fuzz_inputs.py TARGET [libFuzzer options, e.g. -max_total_time=300]

TARGET is ``calfile`` (bytes as a calibration file) or one of the reader
extensions ``csv``, ``npy``, ``parquet``, ``ulg``, ``bin``, ``bag``, ``txt``
(bytes as a data file with that extension, read and then normalised). A
:class:`ecompass.errors.UserError` is the clean outcome of a bad input; any
other exception is a crash: atheris stops, prints the traceback and writes
the input to ``build/fuzz/crash-TARGET-*``. Seeds are written to
``build/fuzz/TARGET/`` and the corpus it grows is kept there.
"""
from __future__ import annotations

import io
import json
import os
import sys
import tempfile

import atheris

import numpy as np  # not instrumented: numpy's own Python would slow every run tenfold

with atheris.instrument_imports(include=["ecompass"]):
    from ecompass import calfile
    from ecompass import io as readers
    from ecompass.errors import UserError
    from ecompass.io import dataflash, motioncal, npy, parquet, rosbag, text_table, ulog  # noqa: F401 - instrumented
    from ecompass.normalise import normalise

TARGETS = ("calfile", "csv", "npy", "parquet", "ulg", "bin", "bag", "txt")
_TMP = tempfile.mkdtemp(prefix="ecompass-fuzz-")


def _seed_calibration() -> bytes:
    return json.dumps({"format": "ecompass-calibration", "version": 1, "model": "full",
                       "offset": [0.05, -0.03, 0.02], "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
                       "conventions": {"mag_axes": "x,y,z", "mag_units": "gauss"},
                       "field_strength": 0.48, "residual_pct": 0.5, "samples": 600}).encode()


def _seed_rows(n=40):
    rng = np.random.default_rng(0)
    t = np.arange(n) * 0.01
    acc = rng.normal(0, 0.1, (n, 3)) + [0, 0, 1]
    mag = rng.normal(0, 0.2, (n, 3)) + [0.2, 0.0, 0.4]
    return np.column_stack([t, acc, mag])


def seeds(target: str) -> list[bytes]:
    """A few valid inputs to start from (mutations of them reach deep into the parsers)."""
    rows = _seed_rows()
    names = ["t", "ax", "ay", "az", "mx", "my", "mz"]
    if target == "calfile":
        return [_seed_calibration()]
    if target in ("csv", "txt"):
        text = ",".join(names) + "\n" + "\n".join(",".join(f"{v:.5g}" for v in r) for r in rows) + "\n"
        out = [text.encode()]
        if target == "txt":
            out.append(b"Raw:8192,0,-8192,16,-32,0,250,-120,400\nRaw:0,0,8192,0,0,0,1,2,3\n")
        return out
    if target == "npy":
        buf = io.BytesIO()
        arr = np.zeros(len(rows), dtype=[(n, float) for n in names])
        for i, n in enumerate(names):
            arr[n] = rows[:, i]
        np.save(buf, arr, allow_pickle=False)
        return [buf.getvalue()]
    if target == "parquet":
        import pyarrow as pa
        import pyarrow.parquet as pq

        buf = io.BytesIO()
        pq.write_table(pa.table({n: rows[:, i] for i, n in enumerate(names)}), buf)
        return [buf.getvalue()]
    shared = os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
    files = {"ulg": "px4/sample.ulg", "bag": "ros1/phidgets_imu_upside_down.bag"}
    if target in files and os.path.exists(os.path.join(shared, files[target])):
        with open(os.path.join(shared, files[target]), "rb") as f:
            return [f.read(60000)]  # the start of the real log: its header and definitions
    return [b"\xa3\x95\x80"]


def one_input(target: str, data: bytes) -> None:
    """Feed ``data`` to ``target``; return normally on success or on a UserError."""
    try:
        if target == "calfile":
            calfile.loads(data.decode("utf-8", errors="strict"), "fuzz.json")
            return
        path = os.path.join(_TMP, "input." + target)
        with open(path, "wb") as f:
            f.write(data)
        rec = readers.read(path)
        with np.errstate(all="ignore"):
            normalise(rec)
    except UserError:
        pass
    except UnicodeDecodeError:
        if target != "calfile":
            raise


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in TARGETS:
        sys.exit(f"usage: {sys.argv[0]} {{{'|'.join(TARGETS)}}} [libFuzzer options]")
    target = sys.argv.pop(1)
    corpus = os.path.join("build", "fuzz", target)
    os.makedirs(corpus, exist_ok=True)
    for i, s in enumerate(seeds(target)):
        with open(os.path.join(corpus, f"seed-{i}"), "wb") as f:
            f.write(s)
    args = sys.argv + [corpus]
    if not any(a.startswith("-artifact_prefix=") for a in args):
        args.insert(1, f"-artifact_prefix={os.path.join('build', 'fuzz', 'crash-' + target + '-')}")
    atheris.Setup(args, lambda data: one_input(target, data))
    atheris.Fuzz()


if __name__ == "__main__":
    main()
