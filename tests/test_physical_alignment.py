"""The magnetometer-to-accelerometer rotation check (ecompass.physical.convention_reasons): a rotation that
only a too-simple model needs is named as such, every other rotation above 10 deg as a convention error."""
import pytest

from ecompass.physical import AXIS_ERROR_MIN_DEG, MAX_ALIGNMENT_DEG, convention_reasons

Q = {"dip_deg": 65.0, "dip_spread_deg": 2.0, "residual_after_pct": 8.5}


def _one(model, details):
    out = convention_reasons(dict(Q, model=model), details)
    assert len(out) == 1
    return out[0]


@pytest.mark.parametrize("model", ["offset", "none"])
def test_a_rotation_tested_beside_a_model_without_soft_iron_is_the_models(model):
    r = _one(model, {"alignment_tested_deg": 18.0})
    assert r.startswith(f"model: the magnetometer-to-accelerometer rotation tested beside the {model} model is "
                        "18.0 deg") and "8.5 % of field-strength residual" in r and "--model diagonal or full" in r


@pytest.mark.parametrize("model, details", [
    ("offset", {"alignment_deg": 18.0}),                 # applied: the fit holds it, so it is the data's
    ("offset", {"alignment_tested_deg": 90.0}),          # an axis map's quarter turn
    ("offset", {"alignment_tested_deg": AXIS_ERROR_MIN_DEG}),
    ("diagonal", {"alignment_tested_deg": 18.0}),        # a model that holds soft iron still needs it
    ("full", {"alignment_deg": 180.0}),
])
def test_other_rotations_above_the_limit_are_convention_errors(model, details):
    r = _one(model, details)
    assert r.startswith("the magnetometer-to-accelerometer rotation is") and "axis-map or sign error" in r


def test_rotations_within_the_limit_pass():
    assert convention_reasons(dict(Q, model="offset"), {"alignment_tested_deg": MAX_ALIGNMENT_DEG}) == []
    assert convention_reasons(dict(Q, model="full"), {"alignment_deg": 3.0}) == []
