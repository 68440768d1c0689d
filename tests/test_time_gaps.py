"""A gap in time with a gyro is said (ecompass.recording.time_gaps): the filter steps over it as over one
sample, so a turn made in it is not integrated; it was fused without a word."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass.cli import main
from ecompass.recording import time_gaps

from broad_edits import BROAD01, broad, save
from conftest import shared


def test_time_gaps_known_answers():
    t = np.r_[np.arange(100) * 0.01, 20.0 + np.arange(100) * 0.01, 22.0 + np.arange(10) * 0.01]
    assert time_gaps(t) == (2, 100, pytest.approx(20.0 - 0.99))
    assert time_gaps(np.arange(1000) * 0.01) == (0, None, 0.0)
    # 50 median steps but under a second: a slow logger's hiccup, not a gap.
    assert time_gaps(np.r_[np.arange(100) * 0.01, 1.49 + np.arange(100) * 0.01])[0] == 0


def test_a_ten_second_gap_with_a_gyro_is_said(tmp_path, capsys):
    pytest.importorskip("vqf")
    a, g = broad(), broad(suffix="_gyr.csv")
    a[30000:, 0] += 10.0
    g[:, 0] = a[:, 0]
    data, side = tmp_path / "gap.csv", tmp_path / "gap_gyr.csv"
    save(data, a)
    save(side, g, header="t,gx,gy,gz")
    assert main(["heading", str(data), "--gyro", str(side), "-o", str(tmp_path / "h.csv")]) == 0
    err = capsys.readouterr().err
    note = [x for x in err.splitlines() if x.startswith("note: time: 1 gap")]
    assert len(note) == 1 and "the longest 10.0 s before data row 30001" in note[0]
    assert "the fused filter restarts after each gap" in note[0]
    assert any(x.startswith("note: fusion: 1 time gap") and "restarts after each" in x for x in err.splitlines())
    assert main(["heading", shared(BROAD01 + ".csv"), "--gyro", shared(BROAD01 + "_gyr.csv"),
                 "-o", str(tmp_path / "h2.csv")]) == 0
    assert "note: time:" not in capsys.readouterr().err


@settings(max_examples=60, deadline=None)
@given(st.integers(200, 3000), st.floats(0.001, 0.05), st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 30.0)),
                                                                  max_size=5), st.integers(0, 2**31 - 1))
def test_one_detector_gives_the_note_and_the_restarts(n, step, cuts, seed):
    # ecompass.recording.gaps: the time note's gaps and the fused filter's restarts from one pass; every gap
    # the note says is one the filter restarts after (the note says so), as the wrappers give them.
    from ecompass.fusion import gap_starts, sample_time
    from ecompass.recording import gaps

    rng = np.random.default_rng(seed)
    d = step * (1 + 0.05 * rng.uniform(-1, 1, n - 1))
    for where, extra in cuts:
        d[int(where * (n - 2))] += extra
    t = np.r_[0.0, np.cumsum(d)]
    ts = sample_time(t)
    g = gaps(t, ts)
    assert (g.count, g.at, g.longest) == time_gaps(t)
    assert np.array_equal(g.restarts, gap_starts(t, ts))
    note = np.flatnonzero(np.diff(t) > max(50 * np.median(np.diff(t)[::max(1, (n - 1) // 10000)]), 1.0)) + 1
    assert len(note) == g.count and set(note) <= set(g.restarts)


def test_a_magnetometer_pause_with_the_imu_going_on_is_not_said_to_restart(tmp_path, capsys):
    # A DataFlash log of PX4's sample with 3 s of MAG messages left out: the IMU rows go on, the filter
    # runs on them and does not restart, and the time note said it did.
    pytest.importorskip("vqf")
    pytest.importorskip("pymavlink")
    from dataflash_writer import px4_sample_as_dataflash

    w, *_ = px4_sample_as_dataflash(shared("px4/sample.ulg"))
    t0 = next(v[0] for name, v in w.messages if name == "IMU") / 1e6
    w.messages = [(name, v) for name, v in w.messages if not (name == "MAG" and 30.0 <= v[0] / 1e6 - t0 < 33.0)]
    log = w.save(str(tmp_path / "magdrop.bin"))
    assert main(["heading", log, "-o", str(tmp_path / "h.csv")]) == 0
    err = capsys.readouterr().err
    note = [x for x in err.splitlines() if x.startswith("note: time:")]
    assert len(note) == 1 and "gap in the magnetometer's rows, the longest 3.0 s" in note[0]
    assert "the IMU rows go on across it" in note[0] and "does not restart" in note[0]
    assert not any("longest 3.0" in x for x in err.splitlines() if x.startswith("note: fusion:"))
