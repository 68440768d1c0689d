"""Property: any finite table written with repr() reads back as the same doubles, whole or in chunks, on both parsers."""
from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ecompass import io
from ecompass.io import text_table
from ecompass.io.chunks import concat

floats = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=arrays(np.float64, st.tuples(st.integers(1, 60), st.just(7)), elements=floats),
       sep=st.sampled_from([",", ";", "\t", " "]), engine=st.sampled_from(["polars", "pyarrow"]),
       rows=st.integers(1, 25), block=st.sampled_from([64, 257, 4096, 1 << 24]))
def test_repr_round_trip(data, sep, engine, rows, block):
    if engine == "polars":
        pytest.importorskip("polars")
    old = text_table._ENGINE, text_table.POLARS_MIN_BYTES
    text_table._ENGINE, text_table.POLARS_MIN_BYTES = engine, 0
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
        text_table._ENGINE, text_table.POLARS_MIN_BYTES = old
        os.unlink(path)
