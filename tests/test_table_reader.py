"""CSV/TSV/whitespace, .npy and .parquet readers; one-line errors with line numbers."""
import numpy as np
import pytest

from conftest import CSV_ENGINES, use_csv_engine
from ecompass import io
from ecompass.errors import UserError


@pytest.fixture(autouse=True, params=CSV_ENGINES)
def csv_engine(request, monkeypatch):
    """Every text-table case runs on each parser (conftest.use_csv_engine)."""
    return use_csv_engine(monkeypatch, request.param)


def write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("header,sep", [
    ("t,ax,ay,az,mx,my,mz", ","),
    ("Time\tAccX\tAccY\tAccZ\tMagX\tMagY\tMagZ", "\t"),
    ("time acc_x acc_y acc_z mag_x mag_y mag_z", " "),
    ("timestamp;accel_x;accel_y;accel_z;magnetometer_x;magnetometer_y;magnetometer_z", ";"),
    ("T,Acc_X [g],Acc_Y [g],Acc_Z [g],Mag_X (G),Mag_Y (G),Mag_Z (G)", ","),
])
def test_header_aliases(tmp_path, header, sep):
    rows = ["1.5,0,0,1,0.2,0,0.4".replace(",", sep), "1.6,0,0.1,1,0.2,0.01,0.4".replace(",", sep)]
    rec = io.read(write(tmp_path, "d.txt" if sep == " " else "d.csv", header + "\n" + "\n".join(rows) + "\n"))
    assert len(rec) == 2 and rec.has_time
    assert np.allclose(rec.t, [0.0, 0.1])
    assert np.allclose(rec.mag[1], [0.2, 0.01, 0.4]) and np.allclose(rec.accel[1], [0, 0.1, 1])


def test_column_order_and_extra_columns(tmp_path):
    p = write(tmp_path, "d.csv", "mz,my,mx,temp,az,ay,ax\n3,2,1,25,6,5,4\n")
    rec = io.read(p)
    assert np.allclose(rec.mag[0], [1, 2, 3]) and np.allclose(rec.accel[0], [4, 5, 6])
    assert not rec.has_time


def test_headerless_six_and_seven_columns(tmp_path):
    assert len(io.read(write(tmp_path, "a.csv", "0,0,1,0.2,0,0.4\n0,0,1,0.2,0,0.4\n"))) == 2
    rec = io.read(write(tmp_path, "b.csv", "10,0,0,1,0.2,0,0.4\n11,0,0,1,0.2,0,0.4\n"))
    assert np.allclose(rec.t, [0, 1])


def test_time_in_microseconds(tmp_path):
    rec = io.read(write(tmp_path, "d.csv", "time_us,ax,ay,az,mx,my,mz\n1000000,0,0,1,1,0,0\n1500000,0,0,1,1,0,0\n"))
    assert np.allclose(rec.t, [0.0, 0.5])


def test_comments_blank_lines_and_nan(tmp_path):
    rec = io.read(write(tmp_path, "d.csv", "# logged by me\nax,ay,az,mx,my,mz\n\n0,0,1,nan,0,0.4\n0,0,1,0.2,0,0.4\n"))
    assert len(rec) == 2 and np.isnan(rec.mag[0, 0])


@pytest.mark.parametrize("text,match", [
    ("ax,ay,az,mx,my,mz\n0,0,1,0.2,0,0.4\n0,0,1,0.2,0\n", "line 3: expected 6 fields, found 5"),
    ("ax,ay,az,mx,my,mz\n0,0,1,0.2,0,0.4\n0,0,1,abc,0,0.4\n", "line 3: field 4 is 'abc'"),
    ("ax,ay,az,mx,my\n0,0,1,0.2,0\n", "no column for mz"),
    ("ax,ay,az,mx,my,mz\n", "no data rows"),
    ("1,2,3\n", "no header and 3 columns"),
])
def test_malformed_rows_are_one_line_errors(tmp_path, text, match):
    p = write(tmp_path, "bad.csv", text)
    with pytest.raises(UserError, match=match) as e:
        io.read(p)
    assert p in str(e.value) and "\n" not in str(e.value)


def test_binary_garbage_is_a_clear_error(tmp_path):
    p = tmp_path / "x.csv"
    p.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(UserError, match="not a text file"):
        io.read(str(p))


def test_missing_file():
    with pytest.raises(UserError, match="no such file"):
        io.read("/nonexistent/file.csv")


def test_npy_plain_and_structured(tmp_path):
    arr = np.array([[0.0, 0, 0, 1, 0.2, 0, 0.4], [0.5, 0, 0, 1, 0.2, 0, 0.4]])
    np.save(tmp_path / "a.npy", arr)
    assert np.allclose(io.read(str(tmp_path / "a.npy")).t, [0, 0.5])
    st = np.zeros(2, dtype=[(n, float) for n in ("mx", "my", "mz", "ax", "ay", "az")])
    st["mx"] = 0.3
    np.save(tmp_path / "b.npy", st)
    assert np.allclose(io.read(str(tmp_path / "b.npy")).mag[:, 0], 0.3)
    np.save(tmp_path / "c.npy", np.zeros((4, 5)))
    with pytest.raises(UserError, match="N x 6"):
        io.read(str(tmp_path / "c.npy"))


def test_parquet(tmp_path):
    pa = pytest.importorskip("pyarrow")
    import pyarrow.parquet as pq

    table = pa.table({"time": [0.0, 1.0], "acc_x": [0.0, 0.0], "acc_y": [0.0, 0.0], "acc_z": [1.0, 1.0],
                      "mag_x": [0.2, 0.3], "mag_y": [0.0, 0.0], "mag_z": [0.4, 0.4]})
    pq.write_table(table, tmp_path / "d.parquet")
    rec = io.read(str(tmp_path / "d.parquet"))
    assert np.allclose(rec.mag[:, 0], [0.2, 0.3]) and rec.format == "parquet"
    (tmp_path / "bad.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(UserError, match="bad.parquet"):
        io.read(str(tmp_path / "bad.parquet"))


def test_a_small_file_does_not_load_polars(tmp_path, csv_engine):
    # polars' import costs more than it saves on a small file: pyarrow parses it (same numbers).
    import subprocess
    import sys

    if csv_engine != "polars":
        pytest.skip("one run is enough: it checks the default choice in a fresh process")
    p = tmp_path / "s.csv"
    p.write_text("t,ax,ay,az,mx,my,mz\n" + "".join(f"{i},0,0,1,0.2,0.1,0.4\n" for i in range(50)))
    code = ("import sys; from ecompass import io; from ecompass.io import text_table; io.read(sys.argv[1]); "
            "print('polars' in sys.modules, text_table.engine(), text_table.engine(1 << 40))")
    r = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "polars", "polars"]


def test_reading_tables_starts_no_arrow_thread_pool(tmp_path):
    # Arrow's pool threads can abort the interpreter at exit ("terminate called without an
    # active exception", exit -6, about 1 run in 60 of `io.read` on a small CSV here). The
    # readers must not start them: the process's OS threads are counted before and after. The
    # CPU pool is set to 4 threads, so using it would add 4; pyarrow's serial CSV reader itself
    # starts one IO read-ahead thread (0 aborts in 300 runs with only that one).
    pa = pytest.importorskip("pyarrow")
    import subprocess
    import sys

    import pyarrow.parquet as pq

    n = 20000
    t = np.arange(n) * 0.01
    csv = tmp_path / "s.csv"
    csv.write_text("t,ax,ay,az,mx,my,mz\n" + "".join(f"{x:.2f},0,0,1,0.2,0.1,0.4\n" for x in t))
    pq.write_table(pa.table({"t": t, "ax": 0 * t, "ay": 0 * t, "az": 1 + 0 * t, "mx": 0.2 + 0 * t,
                             "my": 0.1 + 0 * t, "mz": 0.4 + 0 * t}), tmp_path / "s.parquet")
    gyro = tmp_path / "g.csv"
    gyro.write_text("t,gx,gy,gz\n" + "".join(f"{x:.2f},0,0,0.1\n" for x in t))
    code = (
        "import os, sys, pyarrow, pyarrow.csv, pyarrow.parquet\n"
        "pyarrow.set_cpu_count(4)\n"
        "from ecompass import io\n"
        "from ecompass.io.gyro_sidecar import read_gyro_sidecar\n"
        "tasks = lambda: len(os.listdir('/proc/self/task'))\n"
        "before = tasks()\n"
        "io.read(sys.argv[1]); io.read(sys.argv[2]); list(io.iter_chunks(sys.argv[2], rows=5000))\n"
        "read_gyro_sidecar(sys.argv[3])\n"
        "print(before, tasks())\n")
    r = subprocess.run([sys.executable, "-c", code, str(csv), str(tmp_path / "s.parquet"), str(gyro)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    before, after = map(int, r.stdout.split())
    assert after - before <= 1, f"{after - before} threads started by the readers"


def _units_file(tmp_path, name, acc_head, mag_head, acc_k, mag_k):
    rng = np.random.default_rng(1)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    m = rng.normal(size=(200, 3))
    m *= 0.45 / np.linalg.norm(m, axis=1, keepdims=True)
    rows = "\n".join(",".join(f"{x:.6f}" for x in [i * 0.01, *(d[i] * acc_k), *(m[i] * mag_k)]) for i in range(200))
    head = "t," + ",".join(f"a{c} {acc_head}" for c in "xyz") + "," + ",".join(f"m{c} {mag_head}" for c in "xyz")
    return write(tmp_path, name, head + "\n" + rows + "\n")


def test_units_stated_in_the_header_are_used_and_said(tmp_path):
    from ecompass.normalise import normalise

    rec = io.read(_units_file(tmp_path, "u.csv", "[m/s^2]", "[uT]", 9.80665, 100.0))
    assert rec.conventions["mag_units"] == "ut" and rec.conventions["accel_units"] == "m/s2"
    norm = normalise(rec)
    assert norm.conventions.mag_units == "ut" and norm.conventions.accel_units == "m/s2"
    assert np.allclose(np.linalg.norm(norm.mag, axis=1), 0.45, rtol=1e-5)
    assert any(m.startswith("mag-units: ut, as the header ('mx [uT]') states") for m in norm.messages)
    # mG and uT give the same magnitudes for the Earth's field: the header settles which.
    norm = normalise(io.read(_units_file(tmp_path, "mg.csv", "[g]", "[mG]", 1.0, 1000.0)))
    assert norm.conventions.mag_units == "mgauss"


@pytest.mark.parametrize("acc_head,mag_head,acc_k,mag_k,says", [
    ("[g]", "[G]", 1.0, 100.0, "states the magnetometer in gauss, but the data read as ut"),
    ("[g]", "[uT]", 1.0, 1.0, "states the magnetometer in ut, but the data read as gauss"),
    ("[m/s^2]", "[G]", 1.0, 1.0, "states the accelerometer in m/s2, but the data read as g"),
    ("[g]", "[G]", 9.80665, 1.0, "states the accelerometer in g, but the data read as m/s2"),
])
def test_units_stated_in_the_header_that_the_numbers_contradict_are_refused(tmp_path, capsys, acc_head, mag_head,
                                                                           acc_k, mag_k, says):
    from ecompass.cli import main

    p = _units_file(tmp_path, "bad.csv", acc_head, mag_head, acc_k, mag_k)
    assert main(["heading", p, "-o", str(tmp_path / "h.csv")]) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if "error" in x]
    assert len(err) == 1 and p in err[0] and says in err[0] and "fix the header's unit" in err[0]
    # The user's option settles it.
    fix = ["--mag-units", says.split("read as ")[1]] if "magnetometer" in says else \
        ["--accel-units", says.split("read as ")[1]]
    assert main(["heading", p, *fix, "-o", str(tmp_path / "h2.csv")]) == 0


@pytest.mark.parametrize("block", [64, 1 << 24])
def test_a_comment_line_whose_first_column_is_not_read_is_skipped_in_any_block(tmp_path, block):
    # The comment sits in a column that is not read ("idx") and has the table's field count: only
    # comment handling (polars' when the block holds a "#", pyarrow's cleaning) keeps it out.
    rows = [f"{k},0,0,1,0.2,{k / 10},0.4" for k in range(20)]
    clean = write(tmp_path, "clean.csv", "idx,ax,ay,az,mx,my,mz\n" + "\n".join(rows) + "\n")
    noted = write(tmp_path, "noted.csv", "idx,ax,ay,az,mx,my,mz\n" + "\n".join(rows[:15] + ["#note,9,9,9,9,9,9"]
                                                                              + rows[15:]) + "\n")
    from ecompass.io.text_table import read_text_table

    want, got = read_text_table(clean, block_bytes=block), read_text_table(noted, block_bytes=block)
    assert len(got) == 20 and got.accel.tobytes() == want.accel.tobytes() and got.mag.tobytes() == want.mag.tobytes()


def test_a_small_file_is_parsed_by_numpy_alone_with_pyarrows_numbers(tmp_path, csv_engine):
    # Importing pyarrow costs a small file's start-up more than parsing it: numpy's reader takes it.
    import subprocess
    import sys

    if csv_engine != "polars":
        pytest.skip("one run is enough: it checks the default choice in a fresh process")
    p = tmp_path / "s.csv"
    rng = np.random.default_rng(5)
    rows = rng.normal(size=(300, 7)) * [1, 1, 1, 1, 0.3, 0.3, 0.3]
    p.write_text("t,ax,ay,az,mx,my,mz\n" + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows))
    code = ("import sys; from ecompass import io; r = io.read(sys.argv[1]); "
            "print('pyarrow' in sys.modules, 'polars' in sys.modules); sys.stdout.flush(); "
            "import numpy as np; np.save(sys.argv[2], np.column_stack([r.t, r.accel, r.mag]))")
    out = tmp_path / "a.npy"
    r = subprocess.run([sys.executable, "-c", code, str(p), str(out)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "False"]
    from ecompass.io import text_table

    text_table.NUMPY_MAX_BYTES = 0
    ref = io.read(str(p))
    assert np.load(out).tobytes() == np.column_stack([ref.t, ref.accel, ref.mag]).tobytes()
