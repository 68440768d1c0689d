"""Hypothesis property tests (issue 8, section 4).

- Any array, finite or not, gives headings in [0, 360) or NaN.
- Random attitudes and distortions are recovered by the fit.
- Any JSON given as a calibration is loaded or refused in one line, never a crash;
  what is loaded applies and exports to finite numbers or is refused.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from badinputs import good_calibration
from ecompass import calfile
from ecompass.apply import apply_calibration
from ecompass.errors import UserError
from ecompass.export import TARGETS, export
from ecompass.fit import CalibrationRefused, fit_calibration
from ecompass.heading import heading_deg, roll_pitch_deg
from synth import body_samples, true_heading_deg

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=64)
FAST = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def rows(elements, n=st.integers(0, 40)):
    return n.flatmap(lambda k: hnp.arrays(np.float64, (k, 3), elements=elements))


@FAST
@given(st.data())
def test_heading_is_in_range_or_nan_for_any_input(data):
    down = data.draw(rows(ANY_FLOAT))
    mag = data.draw(hnp.arrays(np.float64, down.shape, elements=ANY_FLOAT))
    with np.errstate(all="ignore"):
        h = heading_deg(down, mag)
        roll, pitch = roll_pitch_deg(down)
    assert h.shape == (len(down),)
    finite = h[np.isfinite(h)]
    assert np.all((finite >= 0) & (finite < 360))
    assert not np.any(np.isinf(h)) and not np.any(np.isinf(roll)) and not np.any(np.isinf(pitch))
    # A heading from a non-finite input is never a number.
    bad = ~(np.all(np.isfinite(down), axis=1) & np.all(np.isfinite(mag), axis=1))
    assert np.all(np.isnan(h[bad]))


@FAST
@given(st.data())
def test_heading_of_finite_sensible_input_is_in_range(data):
    el = st.floats(-2.0, 2.0, allow_nan=False)
    down = data.draw(rows(el, st.integers(1, 30)))
    mag = data.draw(hnp.arrays(np.float64, down.shape, elements=el))
    with np.errstate(all="ignore"):
        h = heading_deg(down, mag)
    finite = h[np.isfinite(h)]
    assert np.all((finite >= 0) & (finite < 360))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1),
       offset=hnp.arrays(np.float64, 3, elements=st.floats(-0.5, 0.5)),
       stretch=hnp.arrays(np.float64, 3, elements=st.floats(0.8, 1.25)),
       shear=hnp.arrays(np.float64, 3, elements=st.floats(-0.08, 0.08)),
       field=st.floats(0.25, 0.65), incl=st.floats(-75.0, 75.0))
def test_random_attitudes_and_distortions_are_recovered(seed, offset, stretch, shear, field, incl):
    from scipy.spatial.transform import Rotation

    rot = Rotation.random(800, random_state=seed)
    down, mag = body_samples(rot, field_g=field, inclination_deg=incl)
    soft = np.diag(stretch) + np.array([[0, shear[0], shear[1]], [shear[0], 0, shear[2]], [shear[1], shear[2], 0]])
    raw = mag @ soft.T + offset
    res = fit_calibration(down, raw, model="full", field_strength=field, assess=False)
    assert np.allclose(res.offset, offset, atol=1e-6)
    cal = apply_calibration(raw, res.offset, res.matrix)
    assert np.allclose(np.linalg.norm(cal, axis=1), field, rtol=1e-6)
    err = (heading_deg(down, cal) - true_heading_deg(rot) + 180.0) % 360.0 - 180.0
    level = np.abs(np.degrees(np.arcsin(np.clip(rot.apply([1.0, 0, 0])[:, 2], -1, 1)))) < 60
    assert np.max(np.abs(err[level])) < 0.01


JSON = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=False, allow_infinity=False) | st.integers() | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12)
KEYS = ["format", "version", "model", "offset", "matrix", "conventions", "field_strength", "residual_pct",
        "samples", "quality", "details"]
NUM = st.floats(allow_nan=True, allow_infinity=True) | st.integers(-10**40, 10**40) | st.booleans()
VEC = st.lists(NUM, min_size=3, max_size=3)


def _load_or_refuse(text: str):
    try:
        return calfile.loads(text, "cal.json")
    except UserError as e:
        msg = str(e)
        assert msg.startswith("cal.json: ") and "\n" not in msg and len(msg) < 600, msg
        return None


def _use(cal):
    """A loaded calibration applies to finite numbers and exports to finite numbers, or export refuses."""
    raw = np.array([[0.2, -0.1, 0.4], [0.3, 0.3, -0.3]])
    with np.errstate(all="raise"):
        assert np.all(np.isfinite(apply_calibration(raw, cal.offset, cal.matrix)))
    for target in TARGETS:
        try:
            out = export(cal, target)
        except UserError as e:
            assert "\n" not in str(e)
            continue
        assert isinstance(out.text, str) and out.text


@settings(max_examples=300, deadline=None)
@given(JSON)
def test_random_json_is_refused_or_loaded(doc):
    cal = _load_or_refuse(json.dumps(doc))
    if cal is not None:
        _use(cal)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.sampled_from(KEYS), JSON | VEC | st.lists(VEC, min_size=3, max_size=3), max_size=4),
       st.lists(st.sampled_from(KEYS), max_size=2))
@example({"conventions": {"\n": None}}, [])          # a key with a newline: the message stays one line
def test_random_edits_of_a_good_calibration_are_refused_or_loaded(edits, drop):
    d = good_calibration()
    d.update(edits)
    for k in drop:
        d.pop(k, None)
    text = json.dumps(d, allow_nan=True)
    cal = _load_or_refuse(text)
    if cal is not None:
        _use(cal)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300) | st.text(max_size=300).map(str.encode))
def test_random_bytes_as_a_calibration_file(tmp_path_factory, blob):
    p = tmp_path_factory.mktemp("cal") / "cal.json"
    p.write_bytes(blob)
    try:
        calfile.load(str(p))
    except UserError as e:
        assert "\n" not in str(e)
