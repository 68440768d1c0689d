"""Calibration file: round trip, validation messages, atomic writes."""
import json
import os

import numpy as np
import pytest

from ecompass import calfile
from ecompass.calfile import Calibration
from ecompass.conventions import Conventions
from ecompass.errors import UserError


def make_cal():
    return Calibration(offset=np.array([0.1, -0.2, 0.03]),
                       matrix=np.array([[1.01, 0.02, 0.0], [0.02, 0.98, 0.01], [0.0, 0.01, 1.0]]),
                       model="full", conventions=Conventions(accel_convention="gravity", mag_axes="y,x,-z"),
                       field_strength=0.45, residual_pct=0.4, samples=1234, quality={"coverage_pct": 87.0})


def test_round_trip(tmp_path):
    p = tmp_path / "cal.json"
    calfile.save(make_cal(), str(p))
    d = json.loads(p.read_text())
    for key in ("format", "version", "model", "offset", "matrix", "apply", "units", "conventions",
                "field_strength", "residual_pct", "samples", "created", "tool"):
        assert key in d
    assert d["format"] == "ecompass-calibration" and d["apply"].startswith("m_cal = M (m_raw - b)")
    back = calfile.load(str(p))
    assert np.allclose(back.offset, make_cal().offset) and np.allclose(back.matrix, make_cal().matrix)
    assert back.conventions.mag_axes == "y,x,-z" and back.conventions.accel_convention == "gravity"
    assert back.samples == 1234 and back.quality["coverage_pct"] == 87.0
    assert not [f for f in os.listdir(tmp_path) if f.endswith(".tmp")]


@pytest.mark.parametrize("edit,match", [
    (lambda d: d.update(format="other"), "not an ecompass calibration"),
    (lambda d: d.update(version=99), "version 99"),
    (lambda d: d.pop("offset"), "'offset' is missing"),
    (lambda d: d.update(offset=[1, 2]), "'offset' must be a list of 3"),
    (lambda d: d.update(matrix=[[1, 0, 0], [0, 1, 0]]), "3x3"),
    (lambda d: d.update(matrix=[[0, 0, 0], [0, 1, 0], [0, 0, 1]]), "singular"),
    (lambda d: d["conventions"].update(accel_convention="upside"), "accel_convention"),
    (lambda d: d["conventions"].update(mag_axes="x,x,z"), "mag_axes"),
])
def test_validation_names_the_field(tmp_path, edit, match):
    d = make_cal().to_dict()
    edit(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d))
    with pytest.raises(UserError, match=match) as e:
        calfile.load(str(p))
    assert str(p) in str(e.value) and "\n" not in str(e.value)


def test_invalid_json_gives_line_number(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{\n "format": "ecompass-calibration",\n oops\n}')
    with pytest.raises(UserError, match="line 3"):
        calfile.load(str(p))


def test_refuses_to_overwrite_input(tmp_path):
    p = tmp_path / "data.csv"
    p.write_text("x")
    with pytest.raises(UserError, match="refusing to overwrite"):
        calfile.save(make_cal(), str(p), inputs=(str(p),))
    assert p.read_text() == "x"
