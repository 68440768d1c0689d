"""Issue 8 section 2: inputs that used to crash end in one line and exit 2 (or a correct result)."""
import json

import numpy as np
import pytest

from ecompass import calfile, wmm
from ecompass.cli import axis_values_attached, main
from ecompass.conventions import parse_axes
from ecompass.errors import UserError
from ecompass.export import TARGETS, export
from ecompass.plausible import screen
from test_calfile import make_cal


def cal_text(**edit):
    d = make_cal().to_dict()
    d.update(edit)
    return json.dumps(d)


@pytest.mark.parametrize("text, match", [
    (cal_text().replace('"samples": 1234', '"samples": Infinity'), "Infinity is not a JSON number"),
    (cal_text().replace('"samples": 1234', '"samples": NaN'), "NaN is not a JSON number"),
    (cal_text().replace('"samples": 1234', '"samples": ' + "9" * 5000), "integer of 5000 digits"),
    (cal_text().replace('"quality": {', '"deep": ' + "[" * 100000 + "]" * 100000 + ', "quality": {'),
     "nested too deeply"),
    (cal_text().replace('"quality": {', '"deep": ' + "[" * 100 + "]" * 100 + ', "quality": {'), "nested more than"),
    (cal_text(offset=[[[0.1]], 0, 0]), "'offset' must be a list of 3"),
    (cal_text(offset=[True, 0.0, 0.0]), "found true"),
    (cal_text(matrix=[[1, 0, 0], [0, 1, 0], [0, 0, False]]), "found false"),
    (cal_text(samples=True), "'samples'"),
    (cal_text(samples=1.5), "'samples'"),
    (cal_text(field_strength="0.4"), "'field_strength'"),
    (cal_text(matrix=[[-1, 0, 0], [0, 1, 0], [0, 0, 1]]), "negative determinant"),
    (cal_text(matrix=[[1, 0, 0], [0, 1, 0], [0, 0, 1e-11]]), "condition number 1e\\+11"),
    (cal_text(matrix=[[1e300, 0, 0], [0, 1e300, 0], [0, 0, 1e300]]), "scales the field"),
    (cal_text(offset=[1e308, 0, 0]), "beyond any magnetometer"),
    (cal_text(conventions={"mag_axes": ",y,z"}), "conventions.mag_axes"),
    (cal_text(conventions={"mag_axes": "x,y,"}), "conventions.mag_axes"),
    (cal_text(conventions={"mag_axes": 3}), "conventions.mag_axes"),
    (cal_text(conventions={"frame": ["z-up"]}), "conventions.frame"),
    (cal_text(model=["full"]), "'model' must be a string"),
    (cal_text(quality=[1]), "'quality' must be an object"),
])
def test_calibration_json_refused_in_one_line(text, match):
    with pytest.raises(UserError, match=match) as e:
        calfile.loads(text, "cal.json")
    assert str(e.value).startswith("cal.json: ") and "\n" not in str(e.value)


def test_well_conditioned_small_matrix_is_accepted():
    cal = calfile.loads(cal_text(matrix=[[1e-5, 0, 0], [0, 1e-5, 0], [0, 0, 1e-5]]))
    assert np.allclose(cal.matrix, 1e-5 * np.eye(3))


def test_calibration_file_errors(tmp_path):
    with pytest.raises(UserError, match="is a folder"):
        calfile.load(str(tmp_path))
    big = tmp_path / "big.json"
    big.write_text(" " * (calfile.MAX_BYTES + 10))
    with pytest.raises(UserError, match="larger than"):
        calfile.load(str(big))
    binary = tmp_path / "bin.json"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(UserError, match="cannot read"):
        calfile.load(str(binary))


@pytest.mark.parametrize("spec", [",y,z", "x,y,", "x,,z", " , , ", "+,y,z", "-,y,z"])
def test_empty_axis_entries(spec):
    with pytest.raises(UserError, match="--mag-axes"):
        parse_axes(spec, "--mag-axes")


def test_axis_value_starting_with_minus_is_attached():
    assert axis_values_attached(["heading", "f", "--mag-axes", "-y,x,z", "--accel-axes", "-x,-y,z"]) == \
        ["heading", "f", "--mag-axes=-y,x,z", "--accel-axes=-x,-y,z"]
    # Other options, and a real option after --mag-axes, are left to argparse.
    assert axis_values_attached(["--mag-axes", "--cal", "-o", "-x"]) == ["--mag-axes", "--cal", "-o", "-x"]
    assert axis_values_attached(["--", "--mag-axes", "-y,x,z"]) == ["--", "--mag-axes", "-y,x,z"]


def test_mag_axes_minus_y_on_the_command_line(tmp_path, capsys):
    data = tmp_path / "in.csv"
    rows = [f"{i * 0.01:.2f},0,0,1,0.2,0.05,-0.4" for i in range(20)]
    data.write_text("t,ax,ay,az,mx,my,mz\n" + "\n".join(rows) + "\n")
    out_a, out_b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["heading", str(data), "--mag-axes", "-y,x,z", "-o", str(out_a)]) == 0
    assert main(["heading", str(data), "--mag-axes=-y,x,z", "-o", str(out_b)]) == 0
    assert out_a.read_text() == out_b.read_text()
    assert main(["heading", str(data), "-o", str(tmp_path / "c.csv")]) == 0
    a = np.genfromtxt(out_a, delimiter=",", names=True)["heading_deg"]
    c = np.genfromtxt(tmp_path / "c.csv", delimiter=",", names=True)["heading_deg"]
    assert not np.allclose(a, c)  # the map was applied, not dropped


@pytest.mark.parametrize("args", [["field", "45,7", "--date", "9999-12-31"],
                                  ["field", "45,7", "--date", "0001-01-01"],
                                  ["field", "45,7", "--date", "2100-01-01"]])
def test_far_dates_are_refused(args, capsys):
    pytest.importorskip("wmm")
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "--date" in err and "cannot be extrapolated" in err


def test_decimal_year_at_the_calendar_ends():
    from datetime import date

    assert wmm.decimal_year(date(9999, 12, 31)) == pytest.approx(9999 + 364 / 365)
    assert wmm.decimal_year(date(2024, 12, 31)) == pytest.approx(2024 + 365 / 366)
    for bad in (float("nan"), float("inf"), 1e12, -5.0):
        with pytest.raises(UserError):
            wmm._date_from_decimal(bad)


def test_screen_sets_impossible_rows_aside():
    down = np.tile([0.0, 0.0, 1.0], (10, 1))
    mag = np.tile([0.2, 0.0, 0.4], (10, 1))
    mag[3] = [1e300, 0.0, 0.0]
    d, m, g, msgs = screen(down, mag, None, "f.csv")
    assert np.isnan(m[3]).all() and np.isnan(d[3]).all() and np.isfinite(m[[0, 1, 2, 4]]).all()
    assert msgs == ["f.csv: 1 row (data row 4) has values no sensor can read (1 magnetometer beyond 100 G, "
                    "1000 g or 1000 rad/s): treated as missing (NaN)"]
    assert np.isfinite(mag[3]).all()  # the input is not changed
    with pytest.raises(UserError, match="check --mag-units"):
        screen(down, mag * 1e5)


def _csv(path, rows):
    path.write_text("t,ax,ay,az,mx,my,mz\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))
    return path


@pytest.mark.parametrize("model", ["auto", "offset", "full", "2d", "note-2d"])
def test_fit_on_degenerate_data_is_refused_not_crashed(tmp_path, model, capsys):
    from synth import attitudes, body_samples

    down, mag = body_samples(attitudes(400, seed=3))
    rows = [[i * 0.01, *(-down[i]), *mag[i]] for i in range(400)]
    rows[100][4] = 1e300
    cases = {"one_1e300_row": rows, "twelve_identical_rows": [rows[5]] * 12,
             "collinear": [[i * 0.01, 0, 0, 1, 0.1 * i, 0.1 * i, 0.1 * i] for i in range(200)]}
    for name, rs in cases.items():
        p = _csv(tmp_path / f"{name}.csv", rs)
        before = p.read_bytes()
        out = tmp_path / f"{name}.json"
        rc = main(["calibrate", str(p), "--model", model, "--accel-convention", "specific-force",
                   "-o", str(out)])
        err = capsys.readouterr().err
        assert rc in (0, 2), (name, err)
        assert "Traceback" not in err
        assert p.read_bytes() == before
        if rc == 2:
            assert not out.exists()
        else:
            calfile.load(str(out))


@pytest.mark.parametrize("target", list(TARGETS))
def test_every_export_of_a_loaded_calibration_is_finite_or_refused(target):
    # The extremes the loader still accepts: largest offset, smallest and largest gain, worst condition.
    edits = [dict(offset=[calfile.MAX_OFFSET_GAUSS] * 3),
             dict(matrix=(np.diag([1e-5, 1e-5, 1e-5 * calfile.MAX_CONDITION * 0.99])).tolist()),
             dict(matrix=(np.diag([1e6, 1e6 / (calfile.MAX_CONDITION * 0.99), 1e6])).tolist()),
             dict(matrix=[[1, 0.9, 0], [0.9, 1, 0], [0, 0, 1]])]
    for e in edits:
        cal = calfile.loads(cal_text(**e))
        try:
            out = export(cal, target)
        except UserError as err:
            assert "\n" not in str(err)
            continue
        assert _all_finite(out.numbers), out.numbers


def _all_finite(x) -> bool:
    if isinstance(x, dict):
        return all(_all_finite(v) for v in x.values())
    if isinstance(x, (list, tuple, np.ndarray)):
        return all(_all_finite(v) for v in np.asarray(x, dtype=object).ravel())
    if isinstance(x, (float, np.floating)):
        return bool(np.isfinite(x))
    return True


def test_ulog_reader_stops_a_resync_loop(tmp_path):
    # pyulog seeks back over a corrupt message; near a cut end it could loop for ever (a fuzzer input
    # took > 120 s). The file's seek stops once the file has been read READ_LIMIT_FACTOR times over.
    from ecompass.io import ulog

    p = tmp_path / "x.ulg"
    p.write_bytes(b"\x01" * 70000)
    with ulog._SeekGuard(open(p, "rb", buffering=0)) as w:
        with pytest.raises(ValueError, match="no progress"):
            for _ in range(ulog.READ_LIMIT_FACTOR * 2 + 2):
                w.read(70000)
                w.seek(0)
        assert w.bytes_read > ulog.READ_LIMIT_FACTOR * 70000
    # Re-reading it fewer times does not trip it.
    with ulog._SeekGuard(open(p, "rb", buffering=0)) as w:
        for _ in range(ulog.READ_LIMIT_FACTOR - 1):
            assert len(w.read(70000)) == 70000
            w.seek(0)
