"""Issue 8, readers: bad .npy/.parquet/text inputs end in one line naming the file and what to do."""
from __future__ import annotations

import numpy as np
import pytest

from conftest import CSV_ENGINES, use_csv_engine
from ecompass import io
from ecompass.errors import UserError

@pytest.fixture(autouse=True, params=CSV_ENGINES)
def csv_engine(request, monkeypatch):
    """Every text-table case runs on each parser (conftest.use_csv_engine)."""
    return use_csv_engine(monkeypatch, request.param)


ROWS = "\n".join(f"{k * 0.01},0,0,1,{0.2 + k * 1e-3},0,0.4" for k in range(20)) + "\n"


def _refused(path, match):
    with pytest.raises(UserError, match=match) as e:
        io.read(str(path))
    msg = str(e.value)
    assert str(path) in msg and "\n" not in msg and len(msg) < 400
    return msg


def _structured(n, extra=None):
    names = ["t", "ax", "ay", "az", "mx", "my", "mz"]
    dt = [(nm, float) for nm in names] + ([extra] if extra else [])
    a = np.zeros(n, dtype=dt)
    if n:
        a["t"] = np.arange(n) * 0.01
        a["az"] = 1.0
        a["mx"] = 0.2 + np.arange(n) * 1e-3
    return a


def test_npy_with_zero_rows(tmp_path):
    np.save(tmp_path / "a.npy", np.zeros((0, 7)))
    _refused(tmp_path / "a.npy", "0 rows")
    np.save(tmp_path / "b.npy", _structured(0))
    _refused(tmp_path / "b.npy", "0 rows")


@pytest.mark.parametrize("dtype,word", [("U8", "text"), ("datetime64[ns]", "dates"), (complex, "complex"),
                                        (bool, "booleans")])
def test_npy_fields_that_are_not_real_numbers(tmp_path, dtype, word):
    a = np.zeros(5, dtype=[("t", float), ("ax", float), ("ay", float), ("az", dtype), ("mx", float),
                           ("my", float), ("mz", float)])
    np.save(tmp_path / "s.npy", a)
    _refused(tmp_path / "s.npy", f"field 'az' holds {word}")
    np.save(tmp_path / "p.npy", np.zeros((5, 7), dtype=dtype))
    _refused(tmp_path / "p.npy", word)


def test_npz_named_npy(tmp_path):
    np.savez(tmp_path / "x.npz", a=np.zeros((5, 7)))
    (tmp_path / "x.npz").rename(tmp_path / "x.npy")
    _refused(tmp_path / "x.npy", r"\.npz archive")


def test_npy_header_claiming_a_trillion_rows(tmp_path):
    p = tmp_path / "big.npy"
    np.save(p, np.zeros((4, 7)))
    raw = p.read_bytes().replace(b"(4, 7)", b"(1000000000000, 7)")
    # Keep the header length a multiple of 64 as numpy writes it.
    head_len = int.from_bytes(raw[8:10], "little")
    header = raw[10:10 + head_len].rstrip(b"\n").rstrip(b" ")
    header = header + b" " * (head_len - 1 - len(header)) + b"\n"
    p.write_bytes(raw[:10] + header[:head_len] + raw[10 + head_len + (len(raw) - len(p.read_bytes())):])
    p.write_bytes(raw[:10] + header + np.zeros((4, 7)).tobytes())
    _refused(p, "header claims shape .1000000000000, 7.")


def test_npy_bit_flipped_header(tmp_path):
    p = tmp_path / "flip.npy"
    np.save(p, np.zeros((4, 7)))
    raw = bytearray(p.read_bytes())
    raw[12] ^= 0xFF
    p.write_bytes(bytes(raw))
    _refused(p, "not a readable .npy|header")


def test_nan_first_timestamp_does_not_make_every_t_nan(tmp_path):
    a = _structured(20)
    a["t"][0] = np.nan
    np.save(tmp_path / "a.npy", a)
    rec = io.read(str(tmp_path / "a.npy"))
    assert np.isnan(rec.t[0]) and np.all(np.isfinite(rec.t[1:])) and rec.t[1] == 0.0
    plain = np.column_stack([a[n] for n in a.dtype.names])
    np.save(tmp_path / "b.npy", plain)
    np.testing.assert_array_equal(io.read(str(tmp_path / "b.npy")).t[1:], rec.t[1:])
    (tmp_path / "c.csv").write_text("t,ax,ay,az,mx,my,mz\n,0,0,1,0.2,0,0.4\n" + ROWS)
    rec = io.read(str(tmp_path / "c.csv"))
    assert np.isnan(rec.t[0]) and rec.t[1] == 0.0


def test_all_nan_time_is_refused(tmp_path):
    a = _structured(10)
    a["t"] = np.nan
    np.save(tmp_path / "a.npy", a)
    _refused(tmp_path / "a.npy", "time column has no number")


def test_parquet_zero_rows_types_and_null_first_time(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    cols = {"t": [None, 0.01, 0.02], "ax": [0.0] * 3, "ay": [0.0] * 3, "az": [1.0] * 3,
            "mx": [0.2, 0.21, 0.22], "my": [0.0] * 3, "mz": [0.4] * 3}
    pq.write_table(pa.table(cols), tmp_path / "a.parquet")
    rec = io.read(str(tmp_path / "a.parquet"))
    assert np.isnan(rec.t[0]) and rec.t[1] == 0.0 and rec.t[2] == pytest.approx(0.01)
    pq.write_table(pa.table({k: pa.array([], pa.float64()) for k in cols}), tmp_path / "empty.parquet")
    _refused(tmp_path / "empty.parquet", "0 rows")
    for typ, vals in ((pa.string(), ["1", "2", "3"]), (pa.bool_(), [True, False, True]),
                      (pa.timestamp("ns"), [0, 1, 2])):
        bad = dict(cols, az=pa.array(vals, typ))
        pq.write_table(pa.table(bad), tmp_path / "bad.parquet")
        _refused(tmp_path / "bad.parquet", "column 'az' is of type")
    # A text column that is not used is no problem.
    pq.write_table(pa.table(dict(cols, device=["a", "b", "c"])), tmp_path / "extra.parquet")
    assert len(io.read(str(tmp_path / "extra.parquet"))) == 3


@pytest.mark.parametrize("cell", ["10_0.05", "0x10", "1d3", "1,5e", "--1", "1.5.2"])
def test_only_plain_numbers_in_cells(tmp_path, cell):
    p = tmp_path / "d.csv"
    p.write_text("t;ax;ay;az;mx;my;mz\n" + ROWS.replace(",", ";") + f"0.3;0;0;1;{cell};0;0.4\n")
    _refused(p, f"line 22: field 5 is '{cell}', not a number")


def test_duplicated_header_column_is_reported_as_such(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("t,ax,ay,az,mx,my,my\n" + ROWS)
    _refused(p, r"header names my twice: column 6 \('my'\) and column 7 \('my'\)")
    p.write_text("t,ax,ay,az,mx,mag_y,my,mz\n" + ROWS.replace(",0.4", ",0,0.4"))
    _refused(p, "names my twice")


def test_gyro_units_from_the_header(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("t,ax,ay,az,mx,my,mz,gx [deg/s],gy [deg/s],gz [deg/s]\n" + ROWS.replace("\n", ",1,2,3\n"))
    rec = io.read(str(p))
    assert rec.conventions == {"gyro_units": "deg/s", "gyro_units_from": "the header ('gx [deg/s]')"}
    assert rec.gyro[0].tolist() == [1, 2, 3]
    p.write_text("t,ax,ay,az,mx,my,mz,gx,gy,gz\n" + ROWS.replace("\n", ",1,2,3\n"))
    assert io.read(str(p)).conventions == {}


def test_dev_zero_and_endless_lines_are_refused_quickly(tmp_path):
    _refused("/dev/zero", "NUL bytes")
    p = tmp_path / "long.csv"
    p.write_bytes(b"t,ax,ay,az,mx,my,mz\n" + b"1" * (3 << 20))
    _refused(p, "longer than 1 MiB")
    p.write_bytes(b"1," * (2 << 20))
    _refused(p, "line 1 is longer than 1 MiB")


def test_a_huge_header_gives_a_short_message(tmp_path):
    p = tmp_path / "wide.csv"
    p.write_text(",".join(f"c{k}" for k in range(100_000)) + "\n" + ",".join("0" * 100_000) + "\n")
    _refused(p, r"no column for ax.*and 99988 more")
    p.write_text(",".join(f"col{k}" for k in range(300_000)) + "\n" + ",".join("0" * 300_000) + "\n")
    _refused(p, "line 1 is longer than 1 MiB")


def test_comment_and_blank_lines_between_rows_keep_line_numbers(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("# head\nt,ax,ay,az,mx,my,mz\n0,0,0,1,0.2,0,0.4\n# note\n\n   \n0.1,0,0,1,0.2,0,0.4\n0.2,0,0,x,0.2,0,0.4\n")
    _refused(p, "line 8: field 4 is 'x'")
    p.write_text("# head\nt,ax,ay,az,mx,my,mz\n0,0,0,1,0.2,0,0.4\n# note\n\n   \n0.1,0,0,1,0.21,0,0.4\n")
    rec = io.read(str(p))
    np.testing.assert_allclose(rec.mag[:, 0], [0.2, 0.21])


def test_whitespace_separated_with_runs_of_spaces(tmp_path):
    p = tmp_path / "d.txt"
    p.write_text("  time   acc_x acc_y acc_z mag_x mag_y mag_z  \n" +
                 "".join(f"  {k * 0.01}   0 0  1  {0.2 + k * 1e-3}  0  0.4   \n" for k in range(20)))
    rec = io.read(str(p))
    assert len(rec) == 20 and rec.t[-1] == pytest.approx(0.19)
    np.testing.assert_allclose(rec.mag[:, 0], 0.2 + np.arange(20) * 1e-3)


def test_rate_gives_seconds_to_a_file_without_time(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("sample,ax,ay,az,mx,my,mz\n" + ROWS)
    rec = io.read(str(p))
    assert not rec.has_time and any("'sample' counts samples" in n for n in rec.info["notes"])
    rec = io.read(str(p), rate=50.0)
    assert rec.has_time and rec.t[1] == pytest.approx(0.02)
    (tmp_path / "t.csv").write_text("t,ax,ay,az,mx,my,mz\n" + ROWS)
    _refused_opts = pytest.raises(UserError, match="has a time column")
    with _refused_opts:
        io.read(str(tmp_path / "t.csv"), rate=50.0)


def test_nine_columns_without_header_hold_the_gyro(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("".join(f"0,0,1,0.1,0.2,0.3,{0.2 + k * 1e-3},0,0.4\n" for k in range(20)))
    rec = io.read(str(p))
    np.testing.assert_allclose(rec.gyro[0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(rec.accel[0], [0, 0, 1])


@pytest.mark.parametrize("make,match", [
    (lambda d: "/dev/zero", "NUL bytes"),
    (lambda d: _write(d / "n.csv", "t,ax,ay,az,mx,my,mz\n" + ROWS + "0.5,0,0,1,10_0.05,0,0.4\n"), "line 22: field 5"),
    (lambda d: _write(d / "w.csv", ",".join(f"c{k}" for k in range(50_000)) + "\n1\n"), "and 49988 more"),
    (lambda d: _npz(d / "z.npy"), ".npz archive"),
])
def test_cli_reader_errors_are_one_short_line(tmp_path, make, match, csv_engine):
    import subprocess
    import sys

    if csv_engine != "polars":
        pytest.skip("the command line uses the default parser; both parsers are covered in-process above")
    path = make(tmp_path)
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", str(path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and match in r.stderr and len(r.stderr) < 400


def _write(p, text):
    p.write_text(text)
    return p


def _npz(p):
    np.savez(str(p) + ".npz", a=np.zeros((3, 7)))
    (p.parent / (p.name + ".npz")).rename(p)
    return p


def test_heading_of_a_file_without_times_names_its_first_column_sample(tmp_path, csv_engine):
    import subprocess
    import sys

    if csv_engine != "polars":
        pytest.skip("the command line uses the default parser")
    p = tmp_path / "d.csv"
    p.write_text("ax,ay,az,mx,my,mz\n" + "".join(f"0,0,1,{0.2 + k * 1e-3},0.05,0.4\n" for k in range(20)))
    out = tmp_path / "h.csv"
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", str(p), "-o", str(out),
                        "--accel-convention", "specific-force"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert out.read_text().splitlines()[0].startswith("sample,")
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", str(p), "-o", str(out), "--rate", "50",
                        "--accel-convention", "specific-force"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    lines = out.read_text().splitlines()
    assert lines[0].startswith("t,") and float(lines[2].split(",")[0]) == pytest.approx(0.02)
