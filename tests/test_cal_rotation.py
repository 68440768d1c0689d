"""A calibration matrix that turns the field (hand-edited, transposed from another convention, an axis map
folded in) is refused on loading (ecompass.calfile.MAX_ROTATION_DEG): a 90 deg turn about z gave headings
95 deg RMS off on half of BROAD 01's rows, unflagged, with exit 0. An export file given as --cal is named."""
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ecompass import calfile

from broad_edits import BROAD01, run_cli
from conftest import shared


@pytest.fixture(scope="module")
def cal(tmp_path_factory):
    """Trial 01's calibration, fitted once."""
    from ecompass.cli import main

    path = tmp_path_factory.mktemp("cal") / "cal.json"
    assert main(["calibrate", shared(BROAD01 + ".csv"), "-o", str(path)]) == 0
    return path


@settings(max_examples=50, deadline=None)
@given(st.floats(0.0, 170.0), st.lists(st.floats(-1, 1), min_size=3, max_size=3),
       st.lists(st.floats(0.5, 2.0), min_size=3, max_size=3))
def test_rotation_deg_is_the_turn_of_the_polar_factor(angle, axis, stretch):
    axis = np.array(axis) + [0.0, 0.0, 1e-3]
    r = Rotation.from_rotvec(np.radians(angle) * axis / np.linalg.norm(axis)).as_matrix()
    q = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    s = q @ np.diag(stretch) @ q.T                       # soft iron: symmetric, positive definite
    assert calfile.rotation_deg(r @ s) == pytest.approx(angle, abs=1e-6)
    assert calfile.rotation_deg(s) == pytest.approx(0.0, abs=1e-6)


def test_a_matrix_that_turns_the_field_is_refused(cal, tmp_path, capsys):
    d = json.loads(cal.read_text())
    d["matrix"] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    edited = tmp_path / "turned.json"
    edited.write_text(json.dumps(d))
    out = tmp_path / "h.csv"
    rc, last = run_cli(capsys, "heading", shared(BROAD01 + ".csv"), "--cal", edited, "-o", out)
    assert rc == 2 and not out.exists()
    assert f"{edited}: field 'matrix' turns the field by 90.0 deg" in last and "re-run ecompass calibrate" in last
    rc, last = run_cli(capsys, "export", edited, "--to", "px4-params", "-o", tmp_path / "p.params")
    assert rc == 2 and "turns the field by 90.0 deg" in last
    # The fitted one (a symmetric matrix, or an alignment within 10 deg) loads.
    assert calfile.rotation_deg(calfile.load(str(cal)).matrix) <= calfile.MAX_ROTATION_DEG


def test_an_export_given_as_the_calibration_is_named(cal, tmp_path, capsys):
    for fmt in ("px4-params", "ardupilot-params", "matlab"):
        exported = tmp_path / f"e.{fmt}"
        rc, _ = run_cli(capsys, "export", cal, "--to", fmt, "-o", exported)
        assert rc == 0
        rc, last = run_cli(capsys, "heading", shared(BROAD01 + ".csv"), "--cal", exported, "-o", tmp_path / "h.csv")
        assert rc == 2 and "written by ecompass export for another tool" in last and ".json file it was exported" in last


@pytest.mark.parametrize("units", [{"offset": "ut", "field_strength": "gauss", "matrix": "dimensionless"},
                                   {"offset": "gauss", "field_strength": "uT", "matrix": "dimensionless"},
                                   "gauss"])
def test_units_other_than_the_ones_read_are_refused(cal, tmp_path, capsys, units):
    # The offset is read in Gauss whatever 'units' says: a file stating uT was used as Gauss, unsaid.
    d = json.loads(cal.read_text())
    d["units"] = units
    edited = tmp_path / "units.json"
    edited.write_text(json.dumps(d))
    rc, last = run_cli(capsys, "heading", shared(BROAD01 + ".csv"), "--cal", edited, "-o", tmp_path / "h.csv")
    assert rc == 2 and str(edited) in last and "units" in last
    d["units"] = {"offset": "Gauss", "field_strength": "gauss", "matrix": "dimensionless"}
    edited.write_text(json.dumps(d))
    assert calfile.load(str(edited)).offset.shape == (3,)
