"""A gap in time with a gyro is said (ecompass.recording.time_gaps): the filter steps over it as over one
sample, so a turn made in it is not integrated; it was fused without a word."""
import numpy as np
import pytest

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
