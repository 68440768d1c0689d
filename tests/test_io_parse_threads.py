"""A large text table's blocks parsed by pyarrow in two threads: the same doubles, errors and rows as one thread."""
from __future__ import annotations

import threading

import numpy as np
import pytest
from conftest import shared

from ecompass import io
from ecompass.errors import UserError
from ecompass.io import text_table
from ecompass.io.chunks import concat


def _arrays(rec):
    return [np.ascontiguousarray(getattr(rec, k)).tobytes() for k in ("t", "accel", "mag")] + \
        [None if rec.gyro is None else rec.gyro.tobytes()]


def _threads(monkeypatch, n, block=4096):
    """pyarrow, ``n`` parse threads, and threads from files past ``block`` bytes (blocks of that size)."""
    pytest.importorskip("pyarrow")
    monkeypatch.setattr(text_table, "_ENGINE", "pyarrow")
    monkeypatch.setattr(text_table, "NUMPY_MAX_BYTES", 0)
    monkeypatch.setattr(text_table, "POLARS_MIN_BYTES", 1 << 62)
    monkeypatch.setattr(text_table, "PARSE_THREADS", n)
    monkeypatch.setattr(text_table, "THREAD_BLOCK_BYTES", block)


def _table(tmp_path, name="a.csv", n=3000, seed=0):
    """Rows with NaN, empty cells, infinities, -0.0, a comment line, a blank line and CRLF line ends."""
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 7)) * np.array([1, 1, 1, 1, 0.4, 0.4, 0.4])
    v[:, 0] = np.arange(n) * 0.01 + 5.0
    lines = ["t,ax,ay,az,mx,my,mz"]
    for i, row in enumerate(v):
        cells = [repr(float(x)) for x in row]
        if i % 97 == 5:
            cells[2] = ""                    # a missing value: NaN
        if i % 211 == 7:
            cells[5] = "nan"
        if i % 401 == 11:
            cells[3] = "-inf"
        if i % 503 == 13:
            cells[6] = "-0.0"
        lines.append(",".join(cells))
        if i == 1500:
            lines.append("# a comment between the rows")
        if i == 2200:
            lines.append("")
    p = tmp_path / name
    p.write_bytes(("\r\n".join(lines[:1200]) + "\r\n" + "\n".join(lines[1200:]) + "\n").encode())
    return str(p)


@pytest.mark.parametrize("block", [4096, 70001])
def test_two_parse_threads_give_the_bits_of_one(tmp_path, monkeypatch, block):
    path = _table(tmp_path)
    _threads(monkeypatch, 1, block)
    one, one_chunks = io.read(path), concat(list(io.iter_chunks(path, rows=777)))
    _threads(monkeypatch, 2, block)
    calls = []
    parse = text_table._parse_block
    monkeypatch.setattr(text_table, "_parse_block",
                        lambda *a: calls.append(threading.current_thread().name) or parse(*a))
    two, two_chunks = io.read(path), concat(list(io.iter_chunks(path, rows=777)))
    assert any(c.startswith("ecompass-csv") for c in calls)          # the threaded path did run
    assert _arrays(two) == _arrays(one) and _arrays(two_chunks) == _arrays(one_chunks) == _arrays(one)
    assert np.isnan(one.accel[5, 1]) and np.isneginf(one.accel[11, 2])


def test_the_shared_recordings_read_the_same_in_two_threads(monkeypatch):
    for rel in ("broad/01_undisturbed_slow_rotation_A.csv", "ros1/phidgets_upside_down.csv"):
        path = shared(rel)
        _threads(monkeypatch, 1, 1 << 16)
        one = io.read(path)
        _threads(monkeypatch, 2, 1 << 16)
        assert _arrays(io.read(path)) == _arrays(one)


def test_a_bad_row_in_a_later_block_is_named_as_in_one_thread(tmp_path, monkeypatch):
    path = _table(tmp_path)
    text = open(path, "rb").read().splitlines(keepends=True)
    text[2500] = b"1.0,2.0,oops,4,5,6,7\n"
    text[2800] = b"1.0,2.0\n"                       # a later bad row: the first one is named
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"".join(text))
    msgs = []
    for n in (1, 2):
        _threads(monkeypatch, n)
        with pytest.raises(UserError) as e:
            io.read(str(bad))
        msgs.append(str(e.value))
    assert msgs[0] == msgs[1] and "line 2501: field 3 is 'oops'" in msgs[0]


def test_a_reader_stopped_early_parses_no_more_and_leaves_no_thread(tmp_path, monkeypatch):
    path = _table(tmp_path, n=20000)
    _threads(monkeypatch, 2)
    calls = []
    parse = text_table._parse_block
    monkeypatch.setattr(text_table, "_parse_block", lambda *a: calls.append(1) or parse(*a))
    before = threading.active_count()
    first = next(io.iter_chunks(path, rows=50))       # what `heading` asks to know whether there is a gyro
    assert len(first) == 50 and len(calls) == 1       # the short first block alone
    chunks = io.iter_chunks(path, rows=3000)
    next(chunks)
    del chunks                                        # stopped with blocks in flight
    assert threading.active_count() == before


def test_large_outputs_in_their_own_memory_maps_read_the_same(tmp_path, monkeypatch):
    # The reader's large output arrays are anonymous memory maps (no huge-page compaction on first
    # touch): the same numbers, writable, and alive after the reader has returned.
    import gc

    path = _table(tmp_path, n=5000)
    monkeypatch.setattr(text_table, "_fresh", lambda shape: np.empty(shape))
    want = io.read(path), concat(list(io.iter_chunks(path, rows=1234)))
    monkeypatch.undo()
    monkeypatch.setattr(text_table, "FRESH_MAP_BYTES", 0)
    got = io.read(path), concat(list(io.iter_chunks(path, rows=1234)))
    gc.collect()
    for g, w in zip(got, want):
        assert _arrays(g) == _arrays(w)
    rec = io.read(path)
    assert rec.mag.base is not None and rec.mag.flags.writeable
    rec.mag[0] = 1.0
    assert rec.mag[0].tolist() == [1.0, 1.0, 1.0]
