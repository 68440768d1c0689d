"""Property: any finite table written with repr() reads back as the same doubles, whole or in chunks, on both parsers."""
from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from conftest import CSV_ENGINES, use_csv_engine
from ecompass import io
from ecompass.io import text_table
from ecompass.io.chunks import concat

floats = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=arrays(np.float64, st.tuples(st.integers(1, 60), st.just(7)), elements=floats),
       sep=st.sampled_from([",", ";", "\t", " "]), engine=st.sampled_from(CSV_ENGINES),
       rows=st.integers(1, 25), block=st.sampled_from([64, 257, 4096, 1 << 24]))
def test_repr_round_trip(data, sep, engine, rows, block):
    mp = pytest.MonkeyPatch()
    use_csv_engine(mp, engine)
    fd, path = tempfile.mkstemp(suffix=".csv")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(sep.join(["t", "ax", "ay", "az", "mx", "my", "mz"]) + "\n")
            for row in data:
                f.write(sep.join(repr(float(v)) for v in row) + "\n")
        rec = text_table.read_text_table(path, block_bytes=block)
        np.testing.assert_array_equal(rec.accel, data[:, 1:4])
        np.testing.assert_array_equal(rec.mag, data[:, 4:7])
        np.testing.assert_array_equal(rec.t, data[:, 0] - data[0, 0])
        chunked = concat(text_table.iter_text_table(path, rows=rows, block_bytes=block))
        assert chunked.t.tobytes() == rec.t.tobytes() and chunked.mag.tobytes() == rec.mag.tobytes()
        assert chunked.accel.tobytes() == rec.accel.tobytes()
    finally:
        mp.undo()
        os.unlink(path)


def _blocks_by_cutting(data: bytes, start: int, size: int, first: int):
    """The blocks as defined: read ``size`` bytes, keep them up to their last line end (the rest
    starts the next block); a block without a line end is read larger."""
    pos, want, out = start, first, []
    while pos < len(data):
        chunk = data[pos:pos + want]
        cut = chunk.rfind(b"\n")
        if cut < 0:
            if pos + want >= len(data):
                out.append((pos, chunk + b"\n"))
                break
            want *= 2
            continue
        out.append((pos, chunk[:cut + 1]))
        pos += cut + 1
        want = size
    return out


@settings(max_examples=60, deadline=None)
@given(lines=st.lists(st.integers(0, 40), min_size=1, max_size=60), size=st.integers(1, 120),
       first=st.integers(1, 120), probe=st.integers(1, 50), start=st.integers(0, 5), last_end=st.booleans())
def test_blocks_found_by_a_probe_are_the_blocks_cut_after_reading(lines, size, first, probe, start, last_end):
    # The reader finds a block's last line end by reading PROBE_BYTES before the block's end;
    # lines longer than the probe (and a last line without a line end) take the cutting path.
    data = b"\n".join(b"x" * n for n in lines) + (b"\n" if last_end else b"")
    fd, path = tempfile.mkstemp(suffix=".csv")
    old = text_table.PROBE_BYTES
    text_table.PROBE_BYTES = probe
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        with open(path, "rb") as f:
            got = list(text_table._blocks(path, f, start, size, first))
        assert got == _blocks_by_cutting(data, start, size, first)
        assert b"".join(b for _, b in got).rstrip(b"\n") == data[start:].rstrip(b"\n")
    finally:
        text_table.PROBE_BYTES = old
        os.unlink(path)
