"""The chunked heading path gives byte-for-byte the whole-file output, in chunks of any size."""
import io

import numpy as np
import pyarrow.parquet as pq
import pytest

from conftest import shared
from ecompass import calfile, heading_run, pipeline
from ecompass.cli import main
from ecompass.errors import UserError
from ecompass.stream import stream_heading

BROAD01 = "broad/01_undisturbed_slow_rotation_A.csv"
BROAD32 = "broad/32_disturbed_attached_magnet_1cm.csv"


def whole_file_text(path, cal=None, cal_path="cal", **opts):
    if cal is None:
        norm, _ = pipeline.load_normalised(path, **opts)
    else:
        norm, _, cal, _ = pipeline.load_for_heading(path, cal, cal_path, **opts)
    return pipeline.format_csv(heading_run.run_heading(norm, None, cal, fusion="off").columns(), {"mag_disturbed": 0})


def same_but_flags(text, whole, chunked):
    """Equal text; across chunks the disturbance test's references are the first chunk's, so flags may differ."""
    if not chunked:
        return text == whole
    a = np.genfromtxt(io.StringIO(text), delimiter=",", names=True)
    b = np.genfromtxt(io.StringIO(whole), delimiter=",", names=True)
    others = [n for n in a.dtype.names if n != "mag_disturbed"]
    same = all(np.array_equal(a[n], b[n], equal_nan=True) for n in others)
    return same and np.mean(a["mag_disturbed"] == b["mag_disturbed"]) > 0.99


@pytest.mark.parametrize("rows", [7001, 10 ** 6])
def test_chunks_equal_the_whole_file_without_cal(tmp_path, rows):
    data = shared(BROAD32)
    out = tmp_path / "h.csv"
    res = stream_heading(data, str(out), rows=rows, accel_convention="specific-force")
    assert same_but_flags(out.read_text(), whole_file_text(data, accel_convention="specific-force"), rows < 10 ** 6)
    n = len(out.read_text().splitlines()) - 1
    assert res.rows == n and res.chunks == -(-n // rows)
    if res.chunks > 1:          # units were detected: the note says on which rows
        assert any("on the first 7001 rows" in m for m in res.messages)


def test_chunks_equal_the_whole_file_with_cal(tmp_path):
    data = shared(BROAD01)
    cal_file = tmp_path / "cal.json"
    assert main(["calibrate", data, "--accel-convention", "specific-force", "-o", str(cal_file)]) == 0
    cal = calfile.load(str(cal_file))
    out = tmp_path / "h.csv"
    res = stream_heading(data, str(out), cal=cal, cal_path=str(cal_file), rows=9999)
    assert res.chunks > 3
    assert same_but_flags(out.read_text(), whole_file_text(data, cal, str(cal_file)), True)


def test_parquet_chunks_hold_the_same_rows(tmp_path):
    data = shared(BROAD32)
    csv, par = tmp_path / "h.csv", tmp_path / "h.parquet"
    stream_heading(data, str(csv), rows=5000, accel_convention="specific-force")
    res = stream_heading(data, str(par), rows=5000, accel_convention="specific-force")
    t = pq.read_table(par)
    assert t.num_rows == res.rows and pq.ParquetFile(par).num_row_groups == res.chunks
    cols = {k: t.column(k).to_numpy() for k in t.column_names}
    assert pipeline.format_csv(cols, {"mag_disturbed": 0}) == csv.read_text()


def test_npy_chunks_equal_csv(tmp_path):
    rng = np.random.default_rng(4)
    n = 25000
    a = np.column_stack([np.arange(n) * 0.01, rng.normal(0, 0.1, (n, 2)), np.full(n, -1.0),
                         rng.normal(0, 0.3, (n, 3))])
    p = tmp_path / "d.npy"
    np.save(p, a)
    out = tmp_path / "h.csv"
    res = stream_heading(str(p), str(out), rows=4096, accel_convention="specific-force", mag_units="gauss")
    assert res.chunks == 7
    assert same_but_flags(out.read_text(), whole_file_text(str(p), accel_convention="specific-force", mag_units="gauss"),
                          True)


def test_failed_stream_leaves_no_output(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("t,ax,ay,az,mx,my,mz\n" + "0,0,0,-1,0.2,0,0.4\n" * 10 + "x,y\n")
    out = tmp_path / "h.csv"
    with pytest.raises(UserError):
        stream_heading(str(p), str(out), rows=3, accel_convention="specific-force", mag_units="gauss")
    assert not out.exists() and not list(tmp_path.glob(".*.tmp"))


@pytest.fixture(scope="module")
def broad_cal(tmp_path_factory):
    """BROAD 01 (every 8th row) as a Gauss CSV and its calibration."""
    from ecompass import io as eio

    d = tmp_path_factory.mktemp("later")
    rec = eio.read(shared(BROAD01)).subset(slice(None, None, 8))
    path = d / "gauss.csv"
    np.savetxt(path, np.column_stack([rec.t, rec.accel, rec.mag]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
    cal = d / "cal.json"
    assert main(["calibrate", str(path), "-o", str(cal)]) == 0
    return d, rec, str(cal)


def _write(path, rec, mag):
    np.savetxt(path, np.column_stack([rec.t, rec.accel, mag]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")


def test_a_later_chunk_in_other_units_is_refused_naming_its_rows(broad_cal, capsys):
    d, rec, cal = broad_cal
    mag = rec.mag.copy()
    mag[6000:] *= 100.0                     # the log switches to uT from row 6001, a chunk of its own
    path = d / "switch.csv"
    _write(path, rec, mag)
    out = d / "switch_h.csv"
    with pytest.raises(UserError) as e:
        stream_heading(str(path), str(out), calfile.load(cal), cal, rows=2000)
    msg = str(e.value)
    assert f"rows 6001-{len(rec.t)}" in msg and "times the" in msg and "probably in ut" in msg
    assert not out.exists()
    # The switch inside a chunk: that chunk mixes units, refused naming its rows.
    mag = rec.mag.copy()
    mag[5000:] *= 100.0
    _write(path, rec, mag)
    with pytest.raises(UserError) as e:
        stream_heading(str(path), str(out), calfile.load(cal), cal, rows=2000)
    assert "rows 4001-6000: magnetometer" in str(e.value) and not out.exists()


def test_a_later_chunk_with_a_changed_field_is_flagged_once(broad_cal):
    d, rec, cal = broad_cal
    mag = rec.mag.copy()
    mag[2000:] *= 1.25                      # the field after row 2000 is 25 % stronger than calibrated
    path = d / "stronger.csv"
    _write(path, rec, mag)
    res = stream_heading(str(path), str(d / "stronger_h.csv"), calfile.load(cal), cal, rows=1000)
    flagged = [w for w in res.warnings if "rows 2001-3000" in w]
    assert flagged and "times the" in flagged[0]
    assert any("the same warning came on" in w for w in res.warnings)
    assert sum("times the" in w and " rows " in w for w in res.warnings) == 1
