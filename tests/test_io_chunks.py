"""Chunked reading gives exactly the whole-file result, on the shared recordings and their .npy/.parquet copies."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import shared

from ecompass import io
from ecompass.io.chunks import concat
from ecompass.io.text_table import iter_text_table, read_text_table

CSVS = ["broad/01_undisturbed_slow_rotation_A.csv", "px4/sample_ulg.csv", "ros1/phidgets_upside_down.csv"]


def _same(a, b):
    assert a.t.tobytes() == b.t.tobytes()
    assert a.accel.tobytes() == b.accel.tobytes() and a.mag.tobytes() == b.mag.tobytes()
    assert (a.gyro is None) == (b.gyro is None)
    if a.gyro is not None:
        assert a.gyro.tobytes() == b.gyro.tobytes()
    assert a.has_time == b.has_time and a.conventions == b.conventions


@pytest.mark.parametrize("engine", ["polars", "pyarrow"])
@pytest.mark.parametrize("rel", CSVS)
def test_chunks_of_the_shared_csvs_are_byte_identical_to_the_whole_file(rel, engine, monkeypatch):
    from ecompass.io import text_table

    if engine == "polars":
        pytest.importorskip("polars")
    monkeypatch.setattr(text_table, "_ENGINE", engine)
    path = shared(rel)
    whole = io.read(path)
    chunks = list(io.iter_chunks(path, rows=1000))
    assert all(len(c) == 1000 for c in chunks[:-1]) and 0 < len(chunks[-1]) <= 1000
    assert [c.info["row_offset"] for c in chunks] == [1000 * k for k in range(len(chunks))]
    _same(concat(chunks), whole)
    # Small blocks: many parser calls, rows cut across blocks.
    small = list(iter_text_table(path, rows=777, block_bytes=4096))
    assert all(len(c) == 777 for c in small[:-1])
    _same(concat(small), whole)
    _same(read_text_table(path, block_bytes=4096), whole)


@pytest.mark.parametrize("rel", CSVS[:2])
def test_npy_and_parquet_copies_read_the_same_whole_and_chunked(tmp_path, rel):
    import pyarrow as pa
    import pyarrow.parquet as pq

    whole = io.read(shared(rel))
    cols = ["t", "ax", "ay", "az", "mx", "my", "mz"]
    raw = np.loadtxt(shared(rel), delimiter=",", skiprows=1)
    np.save(tmp_path / "a.npy", raw)
    st = np.zeros(len(raw), dtype=[(c, float) for c in cols])
    for j, c in enumerate(cols):
        st[c] = raw[:, j]
    np.save(tmp_path / "s.npy", st)
    pq.write_table(pa.table({c: raw[:, j] for j, c in enumerate(cols)}), tmp_path / "a.parquet", row_group_size=1500)
    for name in ("a.npy", "s.npy", "a.parquet"):
        p = str(tmp_path / name)
        one = io.read(p)
        np.testing.assert_array_equal(one.mag, whole.mag)
        np.testing.assert_allclose(one.t, whole.t, rtol=0, atol=1e-12)
        _same(concat(io.iter_chunks(p, rows=999)), one)


def test_parquet_batches_cut_across_chunks_and_row_groups_give_the_same_rows(tmp_path, monkeypatch):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ecompass.io import parquet

    rel = CSVS[0]
    whole = io.read(shared(rel))
    raw = np.loadtxt(shared(rel), delimiter=",", skiprows=1)
    cols = ["t", "ax", "ay", "az", "mx", "my", "mz"]
    p = str(tmp_path / "a.parquet")
    pq.write_table(pa.table({c: raw[:, j] for j, c in enumerate(cols)}), p, row_group_size=1234)
    ref = io.read(p)
    np.testing.assert_array_equal(ref.mag, whole.mag)
    # Batches of 7 rows: chunk ends fall inside batches, batches inside row groups.
    monkeypatch.setattr(parquet, "BATCH_ROWS", 7)
    _same(io.read(p), ref)
    chunks = list(io.iter_chunks(p, rows=1000))
    assert [len(c) for c in chunks[:-1]] == [1000] * (len(chunks) - 1) and sum(map(len, chunks)) == len(ref)
    _same(concat(chunks), ref)


def test_log_formats_are_cut_into_chunks_too():
    path = shared("px4/sample.ulg")
    whole = io.read(path)
    chunks = list(io.iter_chunks(path, rows=2000))
    assert len(chunks) == -(-len(whole) // 2000)
    _same(concat(chunks), whole)


def test_rows_must_be_positive(tmp_path):
    from ecompass.errors import UserError

    with pytest.raises(UserError, match="at least 1"):
        next(io.iter_chunks(shared("px4/sample_ulg.csv"), rows=0))


def test_both_parsers_give_the_same_doubles():
    from ecompass.io import text_table

    pytest.importorskip("polars")
    path = shared(CSVS[0])
    got = {}
    for engine in ("polars", "pyarrow"):
        text_table._ENGINE = engine
        got[engine] = io.read(path)
    text_table._ENGINE = None
    _same(got["polars"], got["pyarrow"])
