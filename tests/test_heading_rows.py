"""The per-sample heading block by block (ecompass.heading_rows) and the pipelined writer
(stream_writer.write_rows): the same bits and the same bytes as all the rows at once."""
import time

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_heading_kernel import assert_bits, edge_cases

from conftest import shared
from ecompass import compiled, write_columns
from ecompass import quaternion as quat
from ecompass.cli import main
from ecompass.heading import attitude_deg
from ecompass.heading_rows import HeadingBlocks, PerSampleRows
from ecompass.physical import MIN_FIELD_TILT_DEG, X_VERTICAL_PITCH_DEG, field_tilt_deg
from ecompass.rows import row_finite, row_norm
from ecompass.write_columns import stream_writer

NAMES = ["t", "roll_deg", "pitch_deg", "heading_deg", "qw", "qx", "qy", "qz", "mag_disturbed"]


def inputs(n, seed=3):
    """Random rows with the edge rows (0/360 wrap, NaN, inf, zero, vertical +x, field along gravity) near the
    start and a NaN run from row 13 to 21, across the 16-row block boundary."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3)) * rng.uniform(0.5, 2, (n, 1))
    m = rng.normal(size=(n, 3)) * 0.5
    ed, em = edge_cases()
    k = min(n, len(ed))
    d[:k], m[:k] = ed[:k], em[:k]
    if n > 40:
        m[13:22] = np.nan
        d[30:34, 1] = np.nan
        d[35], m[35] = [0.0, 0.0, 1.0], [0.3, 0.0, 0.2]     # level, north: atan2 gives +pi, the wrap to 0
    usable = row_finite(m) & (rng.uniform(size=n) > 0.1)
    usable[35:36] = True
    t = np.arange(n) * 0.01
    dist = ~usable | (rng.uniform(size=n) > 0.7)
    return t, d, m, usable, dist


def main_rows(d, m, usable, frame, earth):
    """The per-sample rows as main computed them on the whole arrays (compute_heading, then run_heading)."""
    with np.errstate(all="ignore"):
        h, roll, pitch = attitude_deg(d, m, frame)
        h[field_tilt_deg(d, m) < MIN_FIELD_TILT_DEG] = np.nan
        h = np.where(usable, h, np.nan)
        q = quat.from_triad(d, m, earth)
    q[~usable] = np.nan
    return h, roll, pitch, q


def by_blocks(t, d, m, usable, dist, frame, earth, rows, decl=None):
    blocks = HeadingBlocks(t, PerSampleRows(d, m, usable, frame, earth, row_norm(d), row_norm(m)), dist, "t", decl)
    parts = []
    with np.errstate(all="ignore"):
        for i, a in enumerate(range(0, len(t), rows)):
            cols = blocks.fill(a, min(len(t), a + rows), i % 3)
            parts.append({k: np.array(v) for k, v in cols.items()})   # the slot's buffers are reused
    if not parts:
        with np.errstate(all="ignore"):
            parts.append({k: np.array(v) for k, v in blocks.fill(0, 0, 0).items()})
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}, blocks


@pytest.fixture(params=["compiled", "numpy"])
def kernels(request, monkeypatch):
    if request.param == "compiled" and compiled.columns() is None:
        pytest.skip("compiled kernels not built")
    if request.param == "numpy":
        monkeypatch.setattr(compiled, "_lib", None)
    return request.param


@pytest.mark.parametrize("n", [0, 1, 2, 15, 16, 17, 100, 40001])
@pytest.mark.parametrize("rows", [1, 7, 16, 16384])
@pytest.mark.parametrize("frame,earth", [("z-down", "ned"), ("z-up", "enu")])
def test_blocks_give_the_bits_of_the_whole_arrays(n, rows, frame, earth, kernels):
    if rows == 1 and n > 100:
        return                                   # 40001 one-row blocks: slow, and nothing new
    t, d, m, usable, dist = inputs(n)
    cols, blocks = by_blocks(t, d, m, usable, dist, frame, earth, rows)
    h, roll, pitch, q = main_rows(d, m, usable, frame, earth)
    assert list(cols) == NAMES
    for name, want in (("heading_deg", h), ("roll_deg", roll), ("pitch_deg", pitch), ("qw", q[:, 0]),
                       ("qx", q[:, 1]), ("qy", q[:, 2]), ("qz", q[:, 3]), ("t", t),
                       ("mag_disturbed", dist.astype(float))):
        assert_bits(cols[name], np.ascontiguousarray(want))
    assert blocks.unusable == int((~np.isfinite(h)).sum())
    assert blocks.x_vertical == int(np.count_nonzero(np.abs(pitch) > X_VERTICAL_PITCH_DEG))
    if n > 40:
        assert np.isnan(cols["heading_deg"][13:22]).all() and np.isnan(cols["qw"][13:22]).all()
        assert cols["heading_deg"][35] == 0.0


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 300), rows=st.integers(1, 64), seed=st.integers(0, 2 ** 16))
def test_blocks_property(n, rows, seed):
    t, d, m, usable, dist = inputs(n, seed)
    cols, _ = by_blocks(t, d, m, usable, dist, "z-down", "ned", rows, decl=-7.5)
    h, roll, pitch, q = main_rows(d, m, usable, "z-down", "ned")
    assert_bits(cols["heading_deg"], h)
    assert_bits(cols["roll_deg"], roll)
    assert_bits(cols["qz"], np.ascontiguousarray(q[:, 3]))
    from ecompass.wmm import true_heading_deg

    assert_bits(cols["true_heading_deg"], np.asarray(true_heading_deg(h, -7.5), float))


def write_both(tmp_path, n, rows, suffix=".csv", decl=None, slow=False, monkeypatch=None):
    """The file of write_rows in blocks of ``rows``, and that of one write of all the columns."""
    t, d, m, usable, dist = inputs(n)
    whole, _ = by_blocks(t, d, m, usable, dist, "z-down", "ned", max(1, n), decl)
    a, b = tmp_path / ("blocks" + suffix), tmp_path / ("whole" + suffix)
    with stream_writer(str(b), (), {"mag_disturbed": 0}) as write:
        write(whole)
    if slow:
        # A slow formatter: a slot refilled before its block is formatted would show in the text.
        fmt = write_columns.format_csv_block

        def late(arrs, dec):
            time.sleep(0.002)
            return fmt(arrs, dec)
        monkeypatch.setattr(write_columns, "format_csv_block", late)
    blocks = HeadingBlocks(t, PerSampleRows(d, m, usable, "z-down", "ned", row_norm(d), row_norm(m)), dist, "t",
                           decl)
    w = stream_writer(str(a), (), {"mag_disturbed": 0})
    with w, np.errstate(all="ignore"):
        w.write_rows(n, blocks.fill, rows)
    return a, b


@pytest.mark.parametrize("n", [0, 1, 5, 16, 17, 1000])
@pytest.mark.parametrize("rows", [1, 4, 16, 5000])
@pytest.mark.parametrize("threads", [1, 2])
def test_write_rows_writes_the_bytes_of_one_write(tmp_path, n, rows, threads, monkeypatch, kernels):
    monkeypatch.setattr(write_columns, "FORMAT_THREADS", threads)
    a, b = write_both(tmp_path, n, rows, decl=3.25 if n == 17 else None)
    assert a.read_bytes() == b.read_bytes()
    assert a.read_bytes().startswith(b"t,roll_deg,pitch_deg,heading_deg,qw,qx,qy,qz,mag_disturbed")


def test_a_slot_is_reused_only_after_its_block_is_formatted(tmp_path, monkeypatch):
    monkeypatch.setattr(write_columns, "FORMAT_THREADS", 2)
    a, b = write_both(tmp_path, 300, 7, slow=True, monkeypatch=monkeypatch)
    assert a.read_bytes() == b.read_bytes()


def test_parquet_takes_the_rows_at_once(tmp_path):
    a, b = write_both(tmp_path, 1000, 16, ".parquet")
    assert a.read_bytes() == b.read_bytes() and pq.ParquetFile(a).num_row_groups == 1


def test_an_error_in_a_block_leaves_no_file(tmp_path):
    out = tmp_path / "h.csv"

    def fill(a, b, slot):
        if a >= 32:
            raise RuntimeError("block failed")
        return {"t": np.arange(a, b, dtype=float)}
    w = stream_writer(str(out), ())
    with pytest.raises(RuntimeError, match="block failed"):
        with w:
            w.write_rows(100, fill, 8)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_heading_command_blocks_equal_one_block(tmp_path, monkeypatch):
    # The command on a real recording: blocks of 7 rows give the file and the notes of one block of all rows.
    data = shared("broad/01_undisturbed_slow_rotation_A.csv")
    outs = []
    for rows in (7, 10 ** 7):
        monkeypatch.setattr(write_columns, "PIPE_ROWS", rows)
        out = tmp_path / f"h{rows}.csv"
        assert main(["heading", data, "--fusion", "off", "--location", "52.3,4.9", "-o", str(out)]) == 0
        outs.append(out.read_bytes())
    assert outs[0] == outs[1] and outs[0].count(b"\n") > 1000


@pytest.mark.parametrize("block", [1, 7, 16384])
@pytest.mark.parametrize("n", [0, 1, 17, 1000])
def test_dips_block_by_block_are_the_bits_of_the_whole_arrays(n, block, monkeypatch):
    from ecompass import fusion

    monkeypatch.setattr(fusion, "DIP_BLOCK", block)
    t, d, m, usable, dist = inputs(n)
    d[n // 2:n // 2 + 3] = 0.0                      # zero gravity: 0/0
    wide = np.full((n, 5), 7.0)
    wide[:, 1:4] = m                                 # the field as columns of a wider table
    dn = row_norm(d)
    with np.errstate(all="ignore"):
        want = fusion.dip_deg(d / dn[:, None], m)
    for field in (m, wide[:, 1:4]):
        assert_bits(fusion.dip_of_rows_deg(d, dn, field), want)
