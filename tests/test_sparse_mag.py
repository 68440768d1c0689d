"""Rows without a magnetometer reading (a slower magnetometer in a table at the IMU rate) are said apart
from a disturbed magnetometer: before, 3 rows of 4 without a reading read as "77.8 % disturbed"."""
import re
from importlib import resources

import numpy as np
import pytest

from ecompass.cli import main

COLS = ["t", "ax", "ay", "az", "mx", "my", "mz", "gx", "gy", "gz"]


@pytest.fixture(scope="module")
def sparse(tmp_path_factory):
    path = resources.files("ecompass").joinpath("data/broad_01_demo.csv")
    lines = path.read_text().splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("t,"))
    a = np.genfromtxt(str(path), delimiter=",", skip_header=head, names=True)
    arr = np.column_stack([a[c] for c in COLS])
    arr[np.arange(len(arr)) % 4 != 0, 4:7] = np.nan
    d = tmp_path_factory.mktemp("sparse")
    out = {}
    for name, cols in (("gyro", COLS), ("nogyro", COLS[:7])):
        p = d / f"{name}.csv"
        np.savetxt(p, arr[:, :len(cols)], delimiter=",", header=",".join(cols), comments="", fmt="%.6f")
        out[name] = str(p)
    return d, out


@pytest.mark.parametrize("kind,flags", [("gyro", []), ("nogyro", []), ("gyro", ["--fusion", "off"])])
def test_rows_without_a_reading_are_not_called_disturbed(sparse, capsys, kind, flags):
    d, paths = sparse
    out = d / f"h_{kind}_{len(flags)}.csv"
    assert main(["heading", paths[kind], "-o", str(out), *flags]) == 0
    err = capsys.readouterr().err
    line = next(x for x in err.splitlines() if "magnetometer:" in x)
    m = re.search(r"magnetometer: ([\d.]+) % of rows have no reading .*flagged disturbed: ([\d.]+) % of the rows "
                  r"with one", line)
    assert m, line
    assert float(m.group(1)) == pytest.approx(75.0, abs=0.1)
    assert float(m.group(2)) < 20.0
    h = np.genfromtxt(out, delimiter=",", names=True)
    assert np.all(h["mag_disturbed"][np.arange(len(h)) % 4 != 0] == 1.0)
    fused = kind == "gyro" and not flags
    # Fused, the filter carries the heading between readings; per sample there is none without a reading.
    assert np.isfinite(h["heading_deg"]).mean() == pytest.approx(1.0 if fused else 0.25, abs=0.01)
