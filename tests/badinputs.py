"""A generator of bad inputs for every reader and every command (issue 8, section 4).

Each :class:`Case` is a set of input files (made here, from synthetic data or
from mutations of the real recordings in ``../shared/data``) and one command
line. ``tests/test_bad_inputs.py`` runs every case and asserts a clean outcome:
exit 0 with a correct result, or exit 2 with exactly one ``error:`` line, and
in every case no traceback, no partial output and the inputs unchanged.

To add cases for a new reader or command, write a function that yields
:class:`Case` objects and decorate it with :func:`family`.

Command lines use ``{name}`` for the path of the input file ``name`` and
``{out}`` for the output path (which must not exist after a refusal).
"""
from __future__ import annotations

import io
import json
import random
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from synth import attitudes, body_samples, distort

FAMILIES: dict[str, Callable] = {}
#: The output kinds a command writes, for checking a successful result.
HEADING, CALIBRATION, TEXT, NONE = "heading", "calibration", "text", "none"


@dataclass
class Case:
    """One bad input and the command that reads it.

    Attributes
    ----------
    id : str
        Unique, readable test id.
    files : dict
        File name -> bytes, or a callable returning bytes (made only when the case runs).
    argv : list of str
        Command line after ``ecompass``, with ``{name}`` and ``{out}`` placeholders.
    output : str
        What ``{out}`` holds on success: ``heading``, ``calibration``, ``text`` or ``none``.
    statuses : tuple of int
        Accepted exit statuses (0 means the result is checked for correctness).
    needs : str
        A path in ``../shared/data`` the case is made from ('' for none).
    """

    id: str
    files: dict
    argv: list
    output: str = NONE
    statuses: tuple = (0, 2)
    needs: str = ""
    xfail: str = ""


def family(fn):
    """Register a generator of cases."""
    FAMILIES[fn.__name__] = fn
    return fn


def all_cases(data_dir: Path) -> list[Case]:
    """Every registered family's cases (those needing absent shared data are left out)."""
    out = []
    for fn in FAMILIES.values():
        for c in fn(data_dir):
            if c.needs and not (data_dir / c.needs).exists():
                continue
            out.append(c)
    ids = [c.id for c in out]
    assert len(ids) == len(set(ids)), "duplicate case ids"
    return out


# ------------------------------------------------------------------ base data


def base_rows(n: int = 240, seed: int = 7) -> np.ndarray:
    """Columns t, ax, ay, az (g, specific force), mx, my, mz (Gauss): a full sphere with soft and hard iron."""
    down, mag = body_samples(attitudes(n, seed=seed), field_g=0.48, inclination_deg=62.0)
    soft = np.array([[1.05, 0.03, 0.0], [0.03, 0.97, 0.01], [0.0, 0.01, 1.01]])
    raw = distort(mag, soft, np.array([0.05, -0.03, 0.02]), noise_g=0.002, seed=seed)
    t = np.arange(n) * 0.01
    return np.column_stack([t, -down, raw])


COLUMNS = ["t", "ax", "ay", "az", "mx", "my", "mz"]


def csv_bytes(rows, header=COLUMNS, fmt="{:.6g}", sep=",", eol="\n") -> bytes:
    lines = [sep.join(header)] + [sep.join(fmt.format(v) for v in r) for r in rows]
    return (eol.join(lines) + eol).encode()


def structured(rows, names=COLUMNS, dtype=float):
    arr = np.zeros(len(rows), dtype=[(n, dtype) for n in names])
    for i, n in enumerate(names):
        arr[n] = np.asarray(rows)[:, i] if len(rows) else []
    return arr


def npy_bytes(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()


def parquet_bytes(columns: dict) -> bytes:
    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.table(columns), buf)
    return buf.getvalue()


def flip_bits(data: bytes, n: int, seed: int, start: int = 0) -> bytes:
    """``data`` with ``n`` random bits flipped after byte ``start``."""
    rng = random.Random(seed)
    b = bytearray(data)
    for _ in range(n):
        i = rng.randrange(start, len(b))
        b[i] ^= 1 << rng.randrange(8)
    return bytes(b)


def data_commands(name: str, fname: str, extra=()) -> list[Case]:
    """The three commands that read a data file, on ``fname``."""
    extra = list(extra)
    return [Case(f"{name}-inspect", {}, ["inspect", "{" + fname + "}", *extra], NONE),
            Case(f"{name}-calibrate", {}, ["calibrate", "{" + fname + "}", *extra, "-o", "{out}"], CALIBRATION),
            Case(f"{name}-heading", {}, ["heading", "{" + fname + "}", *extra, "-o", "{out}"], HEADING)]


def with_files(cases, files, **kw):
    for c in cases:
        c.files = files
        for k, v in kw.items():
            setattr(c, k, v)
        yield c


# ------------------------------------------------------------------ text tables


@family
def csv_files(data_dir):
    rows = base_rows()
    good = csv_bytes(rows)
    text = good.decode()
    lines = text.splitlines()

    def edit(i, line):
        ls = list(lines)
        ls[i] = line
        return ("\n".join(ls) + "\n").encode()

    mixed = rows.copy()
    mixed[::2, 4:] *= 1000.0
    nan_mag = rows.copy()
    nan_mag[:, 4:] = np.nan
    zero_mag = rows.copy()
    zero_mag[:, 4:] = 0.0
    backwards = rows.copy()
    backwards[:, 0] = backwards[::-1, 0]
    variants = {
        "empty": b"",
        "header-only": (",".join(COLUMNS) + "\n").encode(),
        "missing-column": csv_bytes(rows[:, :6], COLUMNS[:6]),
        "duplicate-column": csv_bytes(rows, ["t", "ax", "ay", "az", "mx", "mx", "mz"]),
        "word-in-cell": edit(10, "0.1,0,0,1,abc,0.1,0.2"),
        "python-underscore-number": edit(10, "0.1,0,0,1,10_0.05,0.1,0.2"),
        "hex-number": edit(10, "0.1,0,0,1,0x10,0.1,0.2"),
        "infinity-cell": edit(10, "0.1,0,0,1,inf,0.1,0.2"),
        "overflowing-exponent": edit(10, "0.1,0,0,1,1e309,0.1,0.2"),
        "one-1e300-row": edit(10, "0.1,0,0,1,1e300,0.1,0.2"),
        "ragged-row": edit(10, "0.1,0,0,1,0.2"),
        "extra-field": edit(10, "0.1,0,0,1,0.2,0.1,0.2,9,9"),
        "cut-last-line": text[: len(text) - 7].encode(),
        "nan-first-timestamp": edit(1, "nan," + lines[1].split(",", 1)[1]),
        "all-nan-mag": csv_bytes(nan_mag),
        "all-zero-mag": csv_bytes(zero_mag),
        "mixed-units": csv_bytes(mixed),
        "time-backwards": csv_bytes(backwards),
        "one-row": csv_bytes(rows[:1]),
        "twelve-identical-rows": csv_bytes(np.repeat(rows[5:6], 12, axis=0)),
        "crlf": csv_bytes(rows, eol="\r\n"),
        "utf8-bom": b"\xef\xbb\xbf" + good,
        "utf16": text.encode("utf-16"),
        "semicolons": csv_bytes(rows, sep=";"),
        "nul-bytes": good[:400] + b"\x00" * 50 + good[450:],
        "random-bytes": random.Random(3).randbytes(5000),
        "long-line": edit(10, "0.1," + "1" * 2_000_000),
        "wide-header": (",".join(f"c{i}" for i in range(300_000)) + "\n1,2,3\n").encode(),
        "raw-in-comment": b"# logged with firmware Raw: 3\n" + good,
        "rosbag-magic-comment": b"#ROSBAG V2.0 is not in this file\n" + good,
        "only-t": csv_bytes(rows[:, :1], ["t"]),
    }
    for name, content in variants.items():
        yield from with_files(data_commands(f"csv-{name}", "in.csv"), {"in.csv": content})


# ------------------------------------------------------------------ npy and parquet


def _npy_claiming_rows(n_rows: int) -> bytes:
    data = npy_bytes(structured(base_rows(20)))
    # The header is ASCII; make its shape claim n_rows while keeping its length (padding spaces).
    hlen = struct.unpack("<H", data[8:10])[0]
    header = data[10:10 + hlen].decode("latin1")
    new = header.replace("(20,)", f"({n_rows},)")
    new = new[:-1].rstrip() + " " * (hlen - len(new.rstrip()) - 1) + "\n"
    new = new[:hlen]
    return data[:10] + new.encode("latin1") + data[10 + hlen:]


@family
def npy_files(data_dir):
    rows = base_rows()
    good = npy_bytes(structured(rows))
    nan_t = rows.copy()
    nan_t[0, 0] = np.nan
    z = io.BytesIO()
    np.savez(z, a=structured(rows))
    strings = np.array([tuple(str(v) for v in r) for r in rows[:50]], dtype=[(n, "U12") for n in COLUMNS])
    variants = {
        "zero-rows": npy_bytes(structured(rows[:0])),
        "strings": npy_bytes(strings),
        "datetime": npy_bytes(structured(rows[:50].astype("int64"), dtype="datetime64[ms]")),
        "complex": npy_bytes(structured(rows + 0.5j, dtype=complex)),
        "bool": npy_bytes(structured(rows > 0, dtype=bool)),
        "npz-named-npy": z.getvalue(),
        "claims-1e12-rows": _npy_claiming_rows(10**12),
        "nan-first-timestamp": npy_bytes(structured(nan_t)),
        "truncated": good[: len(good) // 2],
        "header-only": good[:128],
        "bit-flips": flip_bits(good, 40, seed=5, start=128),
        "bit-flips-header": flip_bits(good, 3, seed=6, start=10)[:len(good)],
        "one-dimensional": npy_bytes(rows[:, 4].copy()),
        "plain-matrix-9-columns": npy_bytes(np.column_stack([rows[:, 1:], rows[:, 4:]])),
        "plain-matrix-5-columns": npy_bytes(rows[:, :5].copy()),
        "random-bytes": random.Random(4).randbytes(3000),
    }
    for name, content in variants.items():
        yield from with_files(data_commands(f"npy-{name}", "in.npy"), {"in.npy": content})


@family
def parquet_files(data_dir):
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return
    rows = base_rows()
    cols = {n: rows[:, i] for i, n in enumerate(COLUMNS)}
    good = parquet_bytes(cols)
    variants = {
        "zero-rows": lambda: parquet_bytes({n: v[:0] for n, v in cols.items()}),
        "string-column": lambda: parquet_bytes(dict(cols, mx=[str(v) for v in cols["mx"]])),
        "bool-column": lambda: parquet_bytes(dict(cols, mx=cols["mx"] > 0)),
        "null-first-timestamp": lambda: parquet_bytes(dict(cols, t=[None] + list(cols["t"][1:]))),
        "truncated": lambda: good[: len(good) // 2],
        "bit-flips": lambda: flip_bits(good, 30, seed=8, start=4),
        "missing-column": lambda: parquet_bytes({n: v for n, v in cols.items() if n != "mz"}),
    }
    for name, content in variants.items():
        yield from with_files(data_commands(f"parquet-{name}", "in.parquet"), {"in.parquet": content})


# ------------------------------------------------------------------ logs (mutations of the real recordings)


def _shared(data_dir, rel):
    return lambda: (data_dir / rel).read_bytes()


def _cut(data_dir, rel, frac):
    return lambda: (lambda b: b[: int(len(b) * frac)])((data_dir / rel).read_bytes())


def _flipped(data_dir, rel, n, seed, start=0, frac=0.12):
    # On the file's first part only: a whole real log makes each case a full calibration (seconds).
    return lambda: (lambda b: flip_bits(b[: int(len(b) * frac)], n, seed, start))((data_dir / rel).read_bytes())


@family
def log_files(data_dir):
    ulg, bag = "px4/sample.ulg", "ros1/phidgets_imu_upside_down.bag"
    variants = [
        ("ulog-cut-10pct", "in.ulg", _cut(data_dir, ulg, 0.10), ulg),
        ("ulog-cut-header", "in.ulg", _cut(data_dir, ulg, 0.0005), ulg),
        ("ulog-bit-flips", "in.ulg", _flipped(data_dir, ulg, 20, seed=1, start=16), ulg),
        ("ulog-empty", "in.ulg", lambda: b"", ""),
        ("bag-cut-30pct", "in.bag", _cut(data_dir, bag, 0.30), bag),
        ("bag-bit-flips", "in.bag", _flipped(data_dir, bag, 20, seed=2, start=13, frac=0.3), bag),
        ("bag-magic-only", "in.bag", lambda: b"#ROSBAG V2.0\n", ""),
        ("dataflash-garbage", "in.bin", lambda: b"\xa3\x95" + random.Random(9).randbytes(4000), ""),
        ("dataflash-empty", "in.bin", lambda: b"", ""),
        # Found by the fuzzer: \x1d matched the reader's \s, then int() refused it (ValueError).
        ("motioncal-control-chars", "in.txt", lambda: b"Raw:\x1d\x1d0,1,2,3,4,5,6,7,8\n" * 30, ""),
        ("motioncal-cut", "in.txt", lambda: b"Raw:1,2,3,4\nRaw:8192,0,-8192,16,-32,0,250,-120,4", ""),
    ]
    for name, fname, content, needs in variants:
        for c in data_commands(name, fname):
            c.files, c.needs = {fname: content}, needs
            yield c


# ------------------------------------------------------------------ calibration files


def good_calibration() -> dict:
    return {"format": "ecompass-calibration", "version": 1, "model": "full",
            "offset": [0.05, -0.03, 0.02], "matrix": [[0.95, -0.03, 0.0], [-0.03, 1.03, -0.01], [0.0, -0.01, 0.99]],
            "conventions": {"accel_convention": "specific-force", "mag_units": "gauss", "accel_units": "g",
                            "accel_axes": "x,y,z", "mag_axes": "x,y,z", "frame": "z-down"},
            "field_strength": 0.48, "residual_pct": 0.5, "samples": 600}


def bad_calibrations() -> dict:
    g = good_calibration()
    text = json.dumps(g)

    def edit(**kw):
        d = json.loads(text)
        d.update(kw)
        return json.dumps(d).encode()

    return {
        "empty": b"",
        "not-json": b"{format: ecompass}",
        "list": b"[1, 2, 3]",
        "infinity-samples": text.replace('"samples": 600', '"samples": Infinity').encode(),
        "nan-offset": text.replace('"offset": [0.05', '"offset": [NaN').encode(),
        "thousand-digit-integer": text.replace('"samples": 600', '"samples": ' + "7" * 5000).encode(),
        "deeply-nested": text.replace('"samples"', '"x": ' + "[" * 50000 + "]" * 50000 + ', "samples"').encode(),
        "reflecting-matrix": edit(matrix=[[-1, 0, 0], [0, 1, 0], [0, 0, 1]]),
        "near-singular-matrix": edit(matrix=[[1, 0, 0], [0, 1, 0], [0, 0, 1e-11]]),
        "singular-matrix": edit(matrix=[[1, 1, 0], [1, 1, 0], [0, 0, 1]]),
        "boolean-offset": edit(offset=[True, 0, 0]),
        "offset-1e308": edit(offset=[1e308, 0, 0]),
        "matrix-1e300": edit(matrix=[[1e300, 0, 0], [0, 1e300, 0], [0, 0, 1e300]]),
        "string-numbers": edit(offset=["0.1", "0", "0"]),
        "empty-axis-entry": edit(conventions=dict(g["conventions"], mag_axes=",y,z")),
        "trailing-empty-axis": edit(conventions=dict(g["conventions"], accel_axes="x,y,")),
        "unknown-convention": edit(conventions={"mag_gain": 3}),
        "version-99": edit(version=99),
        "version-true": edit(version=True),
        "model-number": edit(model=3),
        "wrong-format": edit(format="something-else"),
        "utf16": text.encode("utf-16"),
        "bit-flips": flip_bits(text.encode(), 5, seed=11),
    }


@family
def calibration_files(data_dir):
    data = csv_bytes(base_rows(200))
    from ecompass.export import TARGETS

    for name, content in bad_calibrations().items():
        files = {"cal.json": content, "in.csv": data}
        yield Case(f"cal-{name}-heading", files, ["heading", "{in.csv}", "--cal", "{cal.json}", "-o", "{out}"],
                   HEADING)
        yield Case(f"cal-{name}-export-px4", files, ["export", "{cal.json}", "--to", "px4-params", "-o", "{out}"],
                   TEXT)
    good = json.dumps(good_calibration()).encode()
    for target in TARGETS:
        yield Case(f"cal-good-export-{target}", {"cal.json": good},
                   ["export", "{cal.json}", "--to", target, "-o", "{out}"], TEXT, statuses=(0,))
    for name in ("reflecting-matrix", "offset-1e308", "near-singular-matrix"):
        for target in ("ardupilot-params", "motioncal", "c-header", "nxp"):
            yield Case(f"cal-{name}-export-{target}", {"cal.json": bad_calibrations()[name]},
                       ["export", "{cal.json}", "--to", target, "-o", "{out}"], TEXT, statuses=(2,))


# ------------------------------------------------------------------ options


@family
def options(data_dir):
    data = {"in.csv": csv_bytes(base_rows(300))}
    bad = {
        "mag-axes-empty-first": ["--mag-axes", ",y,z"],
        "mag-axes-empty-last": ["--mag-axes", "x,y,"],
        "mag-axes-repeated": ["--mag-axes", "x,x,z"],
        "mag-axes-four": ["--mag-axes", "x,y,z,x"],
        "accel-axes-word": ["--accel-axes", "north,east,down"],
        "date-9999": ["--location", "45,7", "--date", "9999-12-31"],
        "date-0001": ["--location", "45,7", "--date", "0001-01-01"],
        "date-month-13": ["--location", "45,7", "--date", "2026-13-01"],
        "date-without-location": ["--date", "2026-01-01"],
        "location-nan": ["--location", "nan,7"],
        "location-inf": ["--location", "45,inf"],
        "location-lat-91": ["--location", "91,0"],
        "location-words": ["--location", "Paris"],
        "instance-negative": ["--instance", "-1"],
        "instance-huge": ["--instance", "99999999999999999999"],
    }
    for name, extra in bad.items():
        yield from with_files(data_commands(f"opt-{name}", "in.csv", extra), data)
    cal_only = {"field-50": ["--field", "50"], "field-1e308": ["--field", "1e308"], "field-nan": ["--field", "nan"],
                "field-negative": ["--field=-0.4"], "inclination-100": ["--inclination", "100"],
                "segment-0": ["--segment", "0"], "segment-word": ["--segment", "x"], "segment-huge": ["--segment", "99"]}
    for name, extra in cal_only.items():
        yield Case(f"opt-{name}-calibrate", data, ["calibrate", "{in.csv}", *extra, "-o", "{out}"], CALIBRATION)
    for date in ("9999-12-31", "0001-01-01", "2026-02-30", "26-1-1"):
        yield Case(f"opt-field-date-{date}", {}, ["field", "45,7", "--date", date], NONE, statuses=(2,))
    for loc in ("95,0", "nan,nan", "45", "45,7,1e400", "45,7,-1e9", ""):
        yield Case(f"opt-field-location-{loc or 'empty'}", {}, ["field", loc], NONE, statuses=(2,))
    yield Case("opt-mag-axes-minus-y", data, ["heading", "{in.csv}", "--mag-axes", "-y,x,z", "-o", "{out}"],
               HEADING, statuses=(0,))
    yield Case("opt-export-bad-units", {"cal.json": json.dumps(good_calibration()).encode()},
               ["export", "{cal.json}", "--to", "c-header", "--units", "furlongs", "-o", "{out}"], TEXT, statuses=(2,))
    yield Case("opt-export-instance-9", {"cal.json": json.dumps(good_calibration()).encode()},
               ["export", "{cal.json}", "--to", "px4-params", "--instance", "9", "-o", "{out}"], TEXT, statuses=(2,))


# ------------------------------------------------------------------ outputs


@family
def outputs(data_dir):
    data = {"in.csv": csv_bytes(base_rows(300))}
    yield Case("out-onto-input", data, ["heading", "{in.csv}", "-o", "{in.csv}"], NONE, statuses=(2,))
    yield Case("out-into-missing-folder", data, ["heading", "{in.csv}", "-o", "{missing/}h.csv"], NONE,
               statuses=(2,))
    yield Case("out-onto-folder", data, ["calibrate", "{in.csv}", "-o", "{folder/}"], NONE, statuses=(2,))
    yield Case("out-demo-onto-file", {"existing": b"keep"}, ["demo", "--out", "{existing}"], NONE, statuses=(2,))
    yield Case("out-export-packet-onto-cal", {"cal.json": json.dumps(good_calibration()).encode()},
               ["export", "{cal.json}", "--to", "motioncal", "--packet", "{cal.json}", "-o", "{out}"], NONE,
               statuses=(2,))
    yield Case("out-data-is-a-folder", {}, ["heading", "{folder/}", "-o", "{out}"], NONE, statuses=(2,))
    yield Case("out-data-missing", {}, ["calibrate", "{missing/}x.csv", "-o", "{out}"], NONE, statuses=(2,))
