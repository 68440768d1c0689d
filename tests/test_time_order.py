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
