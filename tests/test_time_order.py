"""Rows out of time order: the gyro fusion refuses them in one line; the per-sample heading does not need the order."""
from importlib import resources

import numpy as np

from ecompass.cli import main
from ecompass.recording import time_step_back


def test_time_step_back_known_answers():
    assert time_step_back(np.array([0.0, 1.0, 1.0, 2.0])) is None          # a repeated time is not back
    assert time_step_back(np.array([0.0, 1.0, 0.5, 2.0])) == 2
    assert time_step_back(np.array([0.0, np.nan, 1.0, np.nan, 0.9])) == 4  # NaN times are skipped
    assert time_step_back(np.array([3.0])) is None
    assert time_step_back(np.zeros(0)) is None


def test_fused_heading_refuses_rows_out_of_order(tmp_path, capsys):
    text = resources.files("ecompass").joinpath("data/broad_01_demo.csv").read_text().splitlines()
    head = next(i for i, line in enumerate(text) if line.startswith("t,"))
    body = text[head + 1:]
    body[1000:1100] = body[1050:1100] + body[1000:1050]        # two blocks of 50 rows swapped
    src = tmp_path / "swapped_blocks.csv"
    src.write_text("\n".join([text[head]] + body) + "\n")
    out = tmp_path / "h.csv"
    assert main(["heading", str(src), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "error" in x]
    assert len(lines) == 1 and str(src) in lines[0] and "data row 1051" in lines[0] and "--fusion off" in lines[0]
    assert "Traceback" not in err and not out.exists()
    assert main(["heading", str(src), "--fusion", "off", "-o", str(out)]) == 0
    assert len(np.genfromtxt(out, delimiter=",", names=True)) == len(body)


def test_time_repeats_known_answers():
    from ecompass.recording import time_repeats

    assert time_repeats(np.array([0.0, 1.0, 1.0, 2.0, 2.0, 2.0])) == (3, 2)
    assert time_repeats(np.array([0.0, np.nan, 0.0, 1.0])) == (1, 2)      # NaN times are skipped
    assert time_repeats(np.array([0.0, 1.0, 0.5])) == (0, None)
    assert time_repeats(np.zeros(1)) == (0, None)


def _demo_with_rows_repeated(tmp_path, every):
    text = resources.files("ecompass").joinpath("data/broad_01_demo.csv").read_text().splitlines()
    head = next(i for i, line in enumerate(text) if line.startswith("t,"))
    body = text[head + 1:]
    out = []
    for i, line in enumerate(body):
        out += [line, line] if i % every == every - 1 else [line]
    src = tmp_path / f"repeated_{every}.csv"
    src.write_text("\n".join([text[head]] + out) + "\n")
    return src, body


def test_fused_heading_refuses_rows_that_repeat_their_time(tmp_path, capsys):
    # Every 20th row written twice (5 %): each turns the gyro once more; 8.9 deg RMS and 105 deg at worst on the demo.
    src, body = _demo_with_rows_repeated(tmp_path, 20)
    out = tmp_path / "h.csv"
    assert main(["heading", str(src), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if "error" in x]
    assert len(lines) == 1 and str(src) in lines[0] and "177 of 3736 rows repeat the time" in lines[0]
    assert "data row 21" in lines[0] and "--fusion off" in lines[0] and not out.exists()
    assert main(["heading", str(src), "--fusion", "off", "-o", str(out)]) == 0


def test_a_few_repeated_times_are_a_note_and_the_heading_stays(tmp_path, capsys):
    src, body = _demo_with_rows_repeated(tmp_path, 500)           # 7 rows of 3566: 0.2 %
    assert main(["heading", str(src), "-o", str(tmp_path / "h.csv")]) == 0
    notes = [x for x in capsys.readouterr().err.splitlines() if "repeat the time" in x]
    assert len(notes) == 1 and notes[0].startswith("note: time: 7 of 3566 rows") and "data row 501" in notes[0]


def test_a_header_gyro_unit_that_disagrees_is_named_as_the_headers(tmp_path, capsys):
    d = np.genfromtxt(str(resources.files("ecompass").joinpath("data/broad_01_demo.csv")), delimiter=",", names=True)
    a = np.array(d.tolist())
    a[:, 7:10] = np.degrees(a[:, 7:10])
    names = list(d.dtype.names)
    names[7:10] = ["gx [rad/s]", "gy [rad/s]", "gz [rad/s]"]
    src = tmp_path / "deg_as_rad.csv"
    np.savetxt(src, a, delimiter=",", header=",".join(names), comments="", fmt="%.6f")
    assert main(["heading", str(src), "-o", str(tmp_path / "h.csv")]) == 2
    err = [x for x in capsys.readouterr().err.splitlines() if "error" in x]
    assert len(err) == 1 and "the header ('gx [rad/s]') states rad/s" in err[0]
    assert "fix the header's unit, or give --gyro-units deg/s" in err[0]
    assert main(["heading", str(src), "--gyro-units", "deg/s", "-o", str(tmp_path / "h.csv")]) == 0
