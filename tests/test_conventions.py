"""Axis maps, unit and sign detection, and normalisation."""
import numpy as np
import pytest

from ecompass.conventions import (detect_accel_convention, detect_mag_units, format_axes, parse_axes,
                                  signed_permutations)
from ecompass.errors import UserError
from ecompass.normalise import normalise
from ecompass.recording import Recording
from synth import attitudes, body_samples


def test_parse_axes_example_from_the_docs():
    p = parse_axes("y,x,-z")
    file_v = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(p @ file_v, [2.0, 1.0, -3.0])
    assert format_axes(p) == "y,x,-z"


@pytest.mark.parametrize("bad", ["x,y", "x,x,z", "a,b,c", "x,y,z,x", "+-x,y,z"])
def test_parse_axes_rejects_bad_maps(bad):
    with pytest.raises(UserError):
        parse_axes(bad)


def test_48_signed_permutations_round_trip():
    mats = signed_permutations()
    assert len(mats) == 48
    assert len({format_axes(m) for m in mats}) == 48
    for m in mats:
        assert np.array_equal(parse_axes(format_axes(m)), m)
    assert sum(np.linalg.det(m) > 0 for m in mats) == 24


@pytest.mark.parametrize("scale,unit", [(1.0, "gauss"), (100.0, "ut"), (1e5, "nt"), (1e-4, "tesla")])
def test_mag_units_detected_from_magnitude(scale, unit):
    _, mag = body_samples(attitudes(100, seed=2), 0.45, 65)
    assert detect_mag_units(mag * scale).value == unit


def test_accel_sign_from_dip_and_southern_hemisphere():
    down, mag = body_samples(attitudes(200, seed=3), 0.5, 60)
    assert detect_accel_convention(down, mag).value == "gravity"
    assert detect_accel_convention(-down, mag).value == "specific-force"
    # Southern hemisphere: the field points up; a known negative inclination resolves it.
    down_s, mag_s = body_samples(attitudes(200, seed=3), 0.5, -50)
    assert detect_accel_convention(-down_s, mag_s).value == "gravity"       # fooled without a location
    assert detect_accel_convention(-down_s, mag_s, inclination_deg=-50).value == "specific-force"


def test_normalise_applies_axes_units_and_sign():
    down, mag = body_samples(attitudes(300, seed=4), 0.5, 60)
    # A chip-like file: specific force in m/s2, magnetometer in uT with x/y swapped and z inverted.
    accel_file = -down * 9.80665
    mag_file = (mag @ np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]]).T) * 100.0
    rec = Recording(np.arange(300.0), accel_file, mag_file, source="chip.csv")
    n = normalise(rec, mag_axes="y,x,-z", accel_units="auto", mag_units="auto", accel_convention="auto")
    assert n.conventions.mag_units == "ut" and n.conventions.accel_units == "m/s2"
    assert n.conventions.accel_convention == "specific-force"
    assert np.allclose(n.down, down) and np.allclose(n.mag, mag)
    assert any("override with --accel-convention" in m for m in n.messages)
    assert "accel_convention" in n.conventions.detected


def test_normalise_rejects_unknown_choice():
    rec = Recording(np.arange(3.0), np.ones((3, 3)), np.ones((3, 3)))
    with pytest.raises(UserError, match="--mag-units"):
        normalise(rec, mag_units="furlongs")
