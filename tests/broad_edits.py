"""Edited copies of BROAD trial 01 for the careless-user tests: read the shared CSV, save an edit, run the CLI."""
import numpy as np

from conftest import shared

BROAD01 = "broad/01_undisturbed_slow_rotation_A"
HEADER = "t,ax,ay,az,mx,my,mz"


def broad(rows=slice(None), suffix=".csv"):
    """Rows of trial 01's table (``suffix`` ``"_gyr.csv"``: its gyro sidecar), as a float array."""
    return np.loadtxt(shared(BROAD01 + suffix), delimiter=",", skiprows=1)[rows]


def save(path, a, header=HEADER):
    """Write ``a`` as a CSV with ``header``; returns the path as a string."""
    np.savetxt(path, a, delimiter=",", header=header, comments="", fmt="%.6f")
    return str(path)


def run_cli(capsys, *args):
    """Exit status and the last stderr line of ``ecompass ARGS`` (never a traceback)."""
    from ecompass.cli import main

    rc = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return rc, err.strip().splitlines()[-1] if err.strip() else ""
