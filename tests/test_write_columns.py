"""The fixed-decimal CSV writer gives exactly printf's text; Parquet keeps types."""
import io

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from ecompass import write_columns as wc


def savetxt_text(columns, precision=None):
    names = list(columns)
    dec = wc.decimals_for(names, precision)
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    np.savetxt(buf, np.column_stack([np.asarray(columns[k], float) for k in names]), delimiter=",",
               fmt=["%." + str(p) + "f" for p in dec])
    return buf.getvalue()


EDGE = np.array([0.0, -0.0, 1e-5, -1e-5, 0.00005, 0.00015, 0.25, 0.35, 2.5, 359.99995, 359.99994999,
                 -179.99995, 1.0, 9.99995, 99.99995, 123456.7890125, 1e6, -1e6 - 0.5, np.nan, -np.nan,
                 np.inf, -np.inf, 5e-324, 0.1 + 0.2, 1e11, 12345678901.23455])


@pytest.mark.parametrize("p", [0, 1, 4, 6])
def test_edge_values_match_printf(p):
    cols = {"a": EDGE, "b": EDGE[::-1]}
    prec = {"a": p, "b": p}
    assert wc.format_csv(cols, prec) == savetxt_text(cols, prec)


def test_huge_values_take_the_printf_path():
    cols = {"t": np.array([1e300, -2e20, 3.0]), "x": np.array([1.0, 2.0, np.nan])}
    assert wc.format_csv(cols) == savetxt_text(cols)


def test_heading_table_and_blocks():
    rng = np.random.default_rng(5)
    n = 2 * wc.BLOCK_ROWS + 123
    cols = {"t": np.cumsum(rng.uniform(0, 0.02, n)), "roll_deg": rng.uniform(-180, 180, n),
            "pitch_deg": rng.uniform(-90, 90, n), "heading_deg": rng.uniform(0, 360, n)}
    cols["heading_deg"][::97] = np.nan
    assert wc.format_csv(cols) == savetxt_text(cols)
    assert wc.format_csv({"t": np.zeros(0)}) == "t\n"


@settings(max_examples=150, deadline=None)
@given(arrays(float, 30, elements=st.floats(-1e9, 1e9) | st.sampled_from([np.nan, np.inf, -np.inf, -0.0])),
       st.integers(0, 7))
def test_random_values_match_printf(x, p):
    # Rounded near half-way points are where a naive scale-and-round would differ.
    x = np.concatenate([x, np.round(x * 2.0 ** 10) / 2.0 ** 10])
    assert wc.format_csv({"v": x}, {"v": p}) == savetxt_text({"v": x}, {"v": p})


def test_parquet_table_types():
    t = wc.parquet_table({"t": np.array([0.0, 1.0]), "heading_deg": np.array([np.nan, 2.5])})
    assert [str(f.type) for f in t.schema] == ["double", "double"]
    assert np.isnan(t.column("heading_deg").to_numpy()[0])


def test_streamed_write_is_atomic(tmp_path):
    from ecompass.atomic import open_output

    target = tmp_path / "out.csv"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with open_output(str(target), binary=True) as f:
            f.write(b"half")
            raise RuntimeError("stop")
    assert target.read_text() == "old\n" and not list(tmp_path.glob(".*.tmp"))
    wc.write_table(str(target), {"t": np.array([1.0]), "h": np.array([np.nan])})
    assert target.read_text() == "t,h\n1.000000,nan\n"


def _block_text(cols: dict, prec: dict, compiled: bool) -> str:
    names = list(cols)
    dec = wc.decimals_for(names, prec)
    return wc.format_csv_block([np.asarray(cols[k], float) for k in names], dec, compiled=compiled).decode()


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("p", [0, 1, 4, 6, 9, 17])
def test_edge_values_both_writers(p, compiled):
    # The compiled kernel (c/host/fixed_text.c) and the numpy code each give printf's text.
    cols = {"a": EDGE, "b": EDGE[::-1], "c": np.concatenate([EDGE[:-3], [99999999.5, 100000000.4, 4.5e15]])}
    prec = dict.fromkeys(cols, p)
    assert _block_text(cols, prec, compiled) == savetxt_text(cols, prec).split("\n", 1)[1]


def test_compiled_writer_is_used_where_built():
    from ecompass import compiled

    if compiled.columns() is None:
        pytest.skip("compiled kernels not built (no C compiler at install)")
    x = np.array([1.5, -0.0, np.nan, -np.inf, 359.99995])
    assert wc._compiled_block([x, x], [4, 0]) == b"1.5000,2\n-0.0000,-0\nnan,nan\n-inf,-inf\n360.0000,360\n"
    # |x| 10^p at 2^52 or more: the kernel declines and the numpy code (then printf) writes the block.
    assert wc._compiled_block([np.array([2.0 ** 52])], [0]) is None
    assert wc._compiled_block([x], [18]) is None


@settings(max_examples=200, deadline=None)
@given(arrays(float, st.integers(1, 40), elements=st.floats(allow_nan=True, allow_infinity=True)),
       st.integers(0, 17), st.integers(-12, 12))
def test_compiled_and_numpy_writers_agree(x, p, e):
    # Any double at any scale, and values on half-way points of the chosen decimals.
    with np.errstate(all="ignore"):
        x = np.concatenate([x, np.round(x * 10.0 ** e) / 10.0 ** e, (np.floor(x * 10.0 ** p) + 0.5) / 10.0 ** p])
    cols = {"v": x, "w": x[::-1]}
    prec = {"v": p, "w": min(p + 1, 17)}
    assert _block_text(cols, prec, True) == _block_text(cols, prec, False) == \
        savetxt_text(cols, prec).split("\n", 1)[1]


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_blocks_formatted_on_threads_come_in_order(monkeypatch, threads):
    # A table of several blocks is formatted FORMAT_THREADS blocks ahead of the writer, in order.
    monkeypatch.setattr(wc, "BLOCK_ROWS", 1000)
    monkeypatch.setattr(wc, "FORMAT_THREADS", threads)
    rng = np.random.default_rng(7)
    n = 5 * 1000 + 7
    cols = {"t": np.arange(n) * 0.01, "heading_deg": rng.uniform(0, 360, n), "x": rng.normal(size=n) * 1e3}
    cols["heading_deg"][::89] = np.nan
    cols["x"][::131] = -np.inf
    blocks = list(wc.csv_blocks(cols))
    assert len(blocks) == 1 + 6 and b"".join(blocks).decode() == savetxt_text(cols)


def test_a_writer_stopped_early_leaves_no_formatting_thread(monkeypatch):
    import threading

    monkeypatch.setattr(wc, "BLOCK_ROWS", 1000)
    monkeypatch.setattr(wc, "FORMAT_THREADS", 2)
    before = threading.active_count()
    blocks = wc.csv_blocks({"t": np.arange(10_000.0)})
    next(blocks), next(blocks)                      # the header and the first block, then the write fails
    assert threading.active_count() > before
    blocks.close()
    assert threading.active_count() == before
