"""A gyro table whose rows are shifted against the data's by more than the automatic --gyro-offset covers
(0.25 s; a logger whose clock started apart) is refused, naming the shift the rotation shows
(ecompass.gyro_conventions._refuse_shifted_rows). Shifted by 0.5 s it was fused with exit 0: the offset
estimate stopped at its bound (-248.5 ms, applied) and the heading was 22 deg RMS (180 max) off."""
import numpy as np
import pytest

from broad_edits import BROAD01, broad, run_cli, save
from conftest import shared


def _shifted(tmp_path, seconds, t_too=False):
    """BROAD 01's gyro with each row holding the rate ``seconds`` later (ends held); ``t_too``: its t column
    moved alike (one clock, the gyro logger started later)."""
    g = broad(suffix="_gyr.csv")
    k = int(round(abs(seconds) / 0.0035))
    out = g.copy()
    if seconds > 0:
        out[:-k, 1:], out[-k:, 1:] = g[k:, 1:], g[-1, 1:]
    else:
        out[k:, 1:], out[:k, 1:] = g[:-k, 1:], g[0, 1:]
    if t_too:
        out[:, 0] += seconds
    return save(tmp_path / "shifted_gyr.csv", out, "t,gx,gy,gz")


def _heading(path):
    return np.genfromtxt(path, delimiter=",", names=True)["heading_deg"]


@pytest.mark.parametrize("seconds, t_too, said", [(0.5, False, "lead the data's by 0.500 s"),
                                                  (0.5, True, "lead the data's by 0.500 s"),
                                                  (-2.0, False, "lag the data's by 1.999 s")])
def test_shifted_rows_are_refused_with_the_shift(tmp_path, capsys, seconds, t_too, said):
    pytest.importorskip("vqf")
    side = _shifted(tmp_path, seconds, t_too)
    out = tmp_path / "h.csv"
    rc, last = run_cli(capsys, "heading", shared(BROAD01 + ".csv"), "--gyro", side, "-o", out)
    assert rc == 2 and not out.exists()
    assert said in last and "not on the data's clock" in last and "--gyro-offset" in last


def test_the_suggested_offset_gives_the_heading_of_the_right_table(tmp_path, capsys):
    pytest.importorskip("vqf")
    right, moved = tmp_path / "right.csv", tmp_path / "moved.csv"
    rc, _ = run_cli(capsys, "heading", shared(BROAD01 + ".csv"), "--gyro", shared(BROAD01 + "_gyr.csv"), "-o", right)
    assert rc == 0
    side = _shifted(tmp_path, 0.5)
    rc, _ = run_cli(capsys, "heading", shared(BROAD01 + ".csv"), "--gyro", side, "--gyro-offset=-0.5", "-o", moved)
    assert rc == 0
    d = (_heading(moved) - _heading(right) + 180) % 360 - 180
    assert np.sqrt(np.nanmean(d ** 2)) < 0.5


@pytest.mark.parametrize("seconds", [5.0, -5.0])
def test_a_table_whose_clock_only_starts_apart_is_paired_by_row_and_said(tmp_path, capsys, seconds):
    # Same rows, its t column 5 s on (or back): both tables count from their own first row, so the rows are paired
    # one to one on the data's times; the rotation shows no lag, so the heading is the right table's to the byte.
    # That was done with no word; the note names the clock used and the offset dropped.
    pytest.importorskip("vqf")
    from ecompass.cli import main

    right = tmp_path / "right.csv"
    assert main(["heading", shared(BROAD01 + ".csv"), "--gyro", shared(BROAD01 + "_gyr.csv"), "-o", str(right)]) == 0
    assert "t column starts" not in capsys.readouterr().err          # BROAD's own table: the same clock, no note
    g = broad(suffix="_gyr.csv")
    g[:, 0] += seconds
    side = save(tmp_path / "apart_gyr.csv", g, "t,gx,gy,gz")
    out = tmp_path / "h.csv"
    assert main(["heading", shared(BROAD01 + ".csv"), "--gyro", side, "-o", str(out)]) == 0
    err = capsys.readouterr().err
    note = [ln for ln in err.splitlines() if "t column starts" in ln]
    assert len(note) == 1 and f"starts {seconds:+.3f} s from the data file's ({seconds:.3f} s against 0.000 s" in note[0]
    assert "paired one to one on the data file's times" in note[0]
    assert f"{abs(seconds):.3f} s {'later' if seconds > 0 else 'earlier'}" in note[0]
    assert out.read_bytes() == right.read_bytes()


def test_the_clock_note_takes_the_data_files_own_origin(tmp_path, capsys):
    # A data file whose t starts at 1000 s and a gyro table with the same times: one clock, no note.
    pytest.importorskip("vqf")
    from ecompass.cli import main

    a, g = broad(slice(0, 20000)), broad(slice(0, 20000), "_gyr.csv")
    a[:, 0] += 1000.0
    g[:, 0] += 1000.0
    data = save(tmp_path / "late.csv", a)
    side = save(tmp_path / "late_gyr.csv", g, "t,gx,gy,gz")
    assert main(["heading", data, "--gyro", side, "-o", str(tmp_path / "h.csv")]) == 0
    assert "t column starts" not in capsys.readouterr().err
    g[:, 0] -= 1000.0
    side = save(tmp_path / "zero_gyr.csv", g, "t,gx,gy,gz")
    assert main(["heading", data, "--gyro", side, "-o", str(tmp_path / "h2.csv")]) == 0
    assert "starts -1000.000 s from the data file's (0.000 s against 1000.000 s" in capsys.readouterr().err


@pytest.mark.parametrize("amap", ["y,-x,z", "z,y,-x", "-y,-x,-z"])
def test_a_rotated_gyro_axes_on_a_log_that_turns_little_is_refused(capsys, tmp_path, amap):
    # PX4's sample turns 15 deg in half a second in 8 windows only; turns of 3 deg or more decide the map.
    pytest.importorskip("vqf")
    out = tmp_path / "h.csv"
    rc, last = run_cli(capsys, "heading", shared("px4/sample.ulg"), f"--gyro-axes={amap}", "-o", out)
    assert rc == 2 and not out.exists()
    assert f"--gyro-axes {amap}: the gyro disagrees" in last and "a rotation of the axes" in last
    assert last.endswith("pass --gyro-axes x,y,z")


def test_a_gyro_axes_the_data_cannot_decide_is_said(capsys, tmp_path):
    # The ROS bag's field is disturbed on most rows: the small turns fit no map clearly.
    pytest.importorskip("vqf")
    from ecompass.cli import main

    rc = main(["heading", shared("ros1/phidgets_imu_upside_down.bag"), "--gyro-axes=y,-x,z", "-o",
               str(tmp_path / "h.csv")])
    err = capsys.readouterr().err
    assert rc == 0 and "note: gyro-axes: y,-x,z not checked: the data turn too little to tell" in err
    assert "make sure --gyro-axes is right" in err


def test_held_rows_message_names_the_rows_past_the_tables_end():
    from ecompass.gyro_conventions import _held_rows_message

    t = np.arange(10) * 0.1
    late = _held_rows_message(t, 0.25)           # t + 0.25 > 0.9: rows at 0.7, 0.8, 0.9 s
    assert "the last 3 rows (0.7-0.9 s)" in late and "held" in late
    early = _held_rows_message(t, -0.25)         # t - 0.25 < 0: rows at 0, 0.1, 0.2 s
    assert "the first 3 rows (0.0-0.2 s)" in early
    assert "the last row (0.9-0.9 s) falls past" in _held_rows_message(t, 0.05)      # only 0.9 + 0.05 > 0.9
    assert _held_rows_message(t, 0.0) == ""
    assert _held_rows_message(np.array([]), 0.5) == ""


def test_a_given_offset_says_which_rows_hold_the_gyros_end(tmp_path, capsys):
    # --gyro-offset -0.5 moves the table 0.5 s: the first 0.5 s of rows have no reading of their own and hold
    # the gyro's first one; that is said, with the span, not left unflagged and unsaid.
    pytest.importorskip("vqf")
    from ecompass.cli import main

    side = _shifted(tmp_path, 0.5)
    assert main(["heading", shared(BROAD01 + ".csv"), "--gyro", str(side), "--gyro-offset=-0.5",
                 "-o", str(tmp_path / "h.csv")]) == 0
    err = capsys.readouterr().err
    note = [line for line in err.splitlines() if "fall past the gyro table's first reading" in line]
    assert len(note) == 1 and "gyro time offset -0.500 s: the first 143 rows (0.0-0.5 s)" in note[0]
    # ... and those rows, and only those, carry heading_flags bit 2 (the gyro's end reading held).
    flags = np.genfromtxt(tmp_path / "h.csv", delimiter=",", names=True)["heading_flags"]
    assert np.array_equal(np.flatnonzero(flags), np.arange(143)) and set(flags[:143]) == {2.0}
    assert "heading_flags (a bit field" in err and "2: no gyro reading of its own" in err and "143 rows (0.0-0.5 s)" in err
    # The recording with its own table and the automatic offset (+4 ms, not applied) says nothing of it.
    assert main(["heading", shared(BROAD01 + ".csv"), "--gyro", shared(BROAD01 + "_gyr.csv"),
                 "-o", str(tmp_path / "r.csv")]) == 0
    err = capsys.readouterr().err
    assert "fall past the gyro table" not in err and "heading_flags" not in err
    assert "heading_flags" not in open(tmp_path / "r.csv").readline()


def test_held_rows_are_the_noted_ones():
    from ecompass.gyro_conventions import held_rows

    t = np.arange(10) * 0.1
    assert held_rows(t, 0.25).tolist() == [False] * 7 + [True] * 3
    assert held_rows(t, -0.25).tolist() == [True] * 3 + [False] * 7
    assert not held_rows(t, 0.0).any() and held_rows(np.array([]), 0.5).size == 0


def test_online_and_held_bits_add(tmp_path, capsys):
    # --filter-mode online with the same offset: the first 143 rows are settling and held (3), up to 20 s settling (1).
    pytest.importorskip("vqf")
    from ecompass.cli import main

    side = _shifted(tmp_path, 0.5)
    assert main(["heading", shared(BROAD01 + ".csv"), "--gyro", str(side), "--gyro-offset=-0.5", "--filter-mode",
                 "online", "-o", str(tmp_path / "h.csv")]) == 0
    capsys.readouterr()
    h = np.genfromtxt(tmp_path / "h.csv", delimiter=",", names=True)
    want = np.where(h["t"] < 20.0, 1, 0) | np.where(np.arange(len(h)) < 143, 2, 0)
    assert np.array_equal(h["heading_flags"], want)
