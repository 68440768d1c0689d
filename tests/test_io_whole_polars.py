"""A table that polars parses is read whole, in one call from its path: the bits, errors and fall-backs of
the block path."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import shared, use_csv_engine

from ecompass import io
from ecompass.errors import UserError
from ecompass.io import text_table


def _arrays(rec):
    return [np.ascontiguousarray(getattr(rec, k)).tobytes() for k in ("t", "accel", "mag")] + \
        [None if rec.gyro is None else rec.gyro.tobytes()]


def _write(tmp_path, n=5000, seed=0, gyro=False, name="a.csv", header=True, head_lines=(), crlf=False):
    """Rows with infinities, -0.0, exponents and 17-digit numbers."""
    rng = np.random.default_rng(seed)
    ncol = 10 if gyro else 7
    v = rng.normal(size=(n, ncol)) * 10.0 ** rng.integers(-8, 8, size=(n, ncol))
    v[:, 0] = np.arange(n) * 0.01 + 3.0
    if n > 11:
        v[7, 2], v[9, 3], v[11, 4] = np.inf, -0.0, -np.inf
    names = "t,ax,ay,az,gx,gy,gz,mx,my,mz" if gyro else "t,ax,ay,az,mx,my,mz"
    lines = list(head_lines) + ([names] if header else [])
    lines += [",".join(repr(float(x)) for x in row) for row in v]
    p = tmp_path / name
    p.write_bytes((("\r\n" if crlf else "\n").join(lines) + "\n").encode())
    return str(p)


def _whole_calls(monkeypatch):
    """A list of what each :func:`text_table._parse_whole_polars` call returned: True (data) or False (None)."""
    calls, real = [], text_table._parse_whole_polars
    monkeypatch.setattr(text_table, "_parse_whole_polars", lambda *a: calls.append(real(*a)) or calls[-1])
    return calls


def _blocks_only(monkeypatch, block=4096):
    monkeypatch.setattr(text_table, "WHOLE_MAX_BYTES", -1)
    monkeypatch.setattr(text_table, "BLOCK_BYTES", block)


@pytest.mark.parametrize("kw", [{}, {"gyro": True}, {"crlf": True}, {"header": False},
                                {"head_lines": ["", "  ", "\t"]}, {"n": 1}])
def test_a_whole_file_gives_the_bits_of_its_blocks(tmp_path, monkeypatch, kw):
    use_csv_engine(monkeypatch, "polars")
    path = _write(tmp_path, **kw)
    calls = _whole_calls(monkeypatch)
    whole = io.read(path)
    assert [c is not None for c in calls] == [True]
    with monkeypatch.context() as m:
        _blocks_only(m)
        blocks = io.read(path, block_bytes=4096)
    assert _arrays(whole) == _arrays(blocks)
    assert whole.info == blocks.info and whole.conventions == blocks.conventions
    use_csv_engine(monkeypatch, "pyarrow")
    assert _arrays(io.read(path)) == _arrays(whole)


def _edit(path, old: bytes, new: bytes) -> str:
    with open(path, "rb") as f:
        b = f.read()
    assert old in b
    with open(path, "wb") as f:
        f.write(b.replace(old, new, 1))
    return path


@pytest.mark.parametrize("what", ["comment", "indented comment", "label comment", "empty cell", "short row",
                                  "long row", "word", "bom", "header only", "spaces"])
def test_what_the_blocks_treat_apart_goes_to_them(tmp_path, monkeypatch, what):
    """A ``#``, a missing value, a bad row, a byte-order mark before an unnamed first row, whitespace
    separators and a header without rows: the whole-file call gives way, and the result or the message is
    the block path's, to the byte."""
    use_csv_engine(monkeypatch, "polars")
    path = _write(tmp_path, n=300, header=what != "bom")
    row = b"\n" + repr(float(np.arange(300)[40] * 0.01 + 3.0)).encode() + b","
    if what == "comment":
        _edit(path, row, b"\n# a note" + row)
    elif what == "indented comment":
        _edit(path, row, b"\n  # a note, 1, 2" + row)
    elif what == "label comment":
        # A first column that is not read: a comment line there would be a row if polars took it.
        with open(path, "rb") as f:
            b = f.read().replace(b"\n", b"\nx,").replace(b"t,ax", b"label,t,ax", 1)
        with open(path, "wb") as f:
            f.write(b[:-2] + b"#,1,2,3,4,5,6,7\n")
    elif what == "empty cell":
        _edit(path, row, b"\n,")
    elif what == "short row":
        _edit(path, row, b"\n1,2,3" + row)
    elif what == "long row":
        _edit(path, row, b"\n1,2,3,4,5,6,7,8" + row)
    elif what == "word":
        _edit(path, row, b"\n1,2,3,four,5,6,7" + row)
    elif what == "bom":
        _edit(path, b"3.0,", b"\xef\xbb\xbf3.0,")
    elif what == "header only":
        with open(path, "wb") as f:
            f.write(b"t,ax,ay,az,mx,my,mz\n\n")
    elif what == "spaces":
        with open(path, "rb") as f:
            b = f.read().replace(b",", b"  ")
        with open(path, "wb") as f:
            f.write(b)
    calls = _whole_calls(monkeypatch)

    def outcome():
        try:
            return _arrays(io.read(path))
        except UserError as e:
            return str(e)

    got = outcome()
    assert all(c is None for c in calls)
    _blocks_only(monkeypatch)
    assert got == outcome()
    if what in ("short row", "long row", "word"):
        assert "line 42:" in got


def test_the_shared_recordings_read_whole_as_in_blocks(monkeypatch):
    use_csv_engine(monkeypatch, "polars")
    for rel in ("broad/01_undisturbed_slow_rotation_A.csv", "broad/32_disturbed_attached_magnet_1cm.csv"):
        whole = io.read(shared(rel))
        with monkeypatch.context() as m:
            _blocks_only(m, 1 << 16)
            assert _arrays(io.read(shared(rel))) == _arrays(whole)
