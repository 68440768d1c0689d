"""A magnetometer column that never changes while the sensor turns is a dead axis, refused by heading,
calibrate and inspect (ecompass.physical.dead_axis_reason); the heading from two axes was written with exit 0."""
import numpy as np
import pytest

from ecompass import physical

from broad_edits import HEADER, broad as _broad, run_cli as _run, save as _save


@pytest.mark.parametrize("col, value", [(6, 0.0), (5, 0.158218)])
@pytest.mark.parametrize("command", ["heading", "calibrate", "inspect"])
def test_a_dead_magnetometer_axis_is_refused(tmp_path, capsys, col, value, command):
    a = _broad(slice(None, None, 4))
    a[:, col] = value
    path = _save(tmp_path / "dead.csv", a)
    extra = ["-o", str(tmp_path / "out")] if command != "inspect" else []
    rc, last = _run(capsys, command, path, *extra)
    name = HEADER.split(",")[col]
    assert rc == 2
    assert f"column {name!r} (magnetometer {name[1]}) holds {value:g} on all" in last and "a dead axis" in last


def test_a_still_capture_with_a_constant_column_is_not_a_dead_axis():
    rng = np.random.default_rng(1)
    acc = np.tile([0.0, 0.0, 1.0], (2000, 1)) + rng.normal(0, 1e-3, (2000, 3))
    mag = np.tile([0.2, 0.0, 0.4], (2000, 1))
    assert physical.dead_axis_reason(acc, mag) is None       # nothing turns: a constant field is right
