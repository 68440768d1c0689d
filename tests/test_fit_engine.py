"""The calibration engine: recovery of known calibrations, robustness, selection."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ecompass.apply import apply_calibration
from ecompass.fit import CalibrationRefused, fit_calibration
from ecompass.fit import simulate as sim
from ecompass.fit.robust import robust_algebraic_fit
from ecompass.heading import heading_deg

FAST = settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def scenario(kind="sphere", n=1500, seed=0, offset=(0.08, -0.05, 0.12), soft=None, mis=None, incl=60.0,
             noise=0.002, accel_noise=0.003, outliers=0.0):
    rng = np.random.default_rng(seed)
    soft = sim.soft_iron(0.05, seed) if soft is None else soft
    truth = sim.Truth(np.asarray(offset, float), soft, np.eye(3) if mis is None else mis, 0.5, incl)
    rot = {"sphere": lambda: sim.attitudes_sphere(n, rng),
           "tilt30": lambda: sim.attitudes_tilt(n, rng, 30.0),
           "level": lambda: sim.attitudes_level(n, rng, 3.0),
           "flat": lambda: sim.attitudes_level(n, rng, 1e-9)}[kind]()
    down, raw, bad = sim.samples(rot, truth, rng, noise, accel_noise, outliers, (0.1, 1.0))
    return truth, down, raw, bad


def heading_ratio(truth, b, m, seed=99, n=4000):
    """RMS heading error on a tilted test set, relative to the true calibration's."""
    rng = np.random.default_rng(seed)
    rot = sim.attitudes_test(n, rng, 60.0)
    d, raw, _ = sim.samples(rot, truth, rng, 0.002, 0.003)
    ref = sim.true_heading_deg(rot)

    def rms(bb, mm):
        e = (heading_deg(d, apply_calibration(raw, bb, mm)) - ref + 180) % 360 - 180
        return np.sqrt(np.mean(e ** 2))

    return rms(b, m) / rms(truth.offset, truth.matrix)


def unit_det(m):
    return m / np.cbrt(np.linalg.det(m))


# ---------------------------------------------------------------- recovery


@FAST
@given(b=st.tuples(*[st.floats(-0.3, 0.3)] * 3), spread=st.floats(0.0, 0.2), seed=st.integers(0, 10_000))
def test_offset_and_symmetric_soft_iron_are_recovered(b, spread, seed):
    soft = sim.soft_iron(spread, seed)
    truth, down, raw, _ = scenario(n=800, seed=seed, offset=b, soft=soft, noise=0.001)
    res = fit_calibration(down, raw, model="full", align="off", assess=False)
    assert np.allclose(res.offset, b, atol=3e-3)
    assert np.allclose(unit_det(res.matrix), unit_det(truth.matrix), atol=1e-2)


@FAST
@given(angle=st.floats(1.5, 6.0), seed=st.integers(0, 10_000))
def test_misalignment_rotation_is_recovered(angle, seed):
    mis = sim.rotation_deg(angle, seed)
    truth, down, raw, _ = scenario(n=1000, seed=seed, mis=mis, noise=0.001, accel_noise=0.001)
    res = fit_calibration(down, raw, model="full", align="auto", assess=False)
    assert res.aligned
    r_fit = res.details["alignment_rotation"]
    err = Rotation.from_matrix(r_fit @ mis).magnitude()      # the fit undoes R_mis
    assert np.degrees(err) < 0.3
    assert heading_ratio(truth, res.offset, res.matrix) < 1.05


@FAST
@given(seed=st.integers(0, 10_000))
def test_outliers_are_rejected_and_counted(seed):
    truth, down, raw, bad = scenario(n=1000, seed=seed, outliers=0.05)
    res = fit_calibration(down, raw, assess=False)
    assert np.allclose(res.offset, truth.offset, atol=3e-3)
    # Every disturbance that moves the true field magnitude by more than 10 sigma is
    # rejected (one nearly along the sphere keeps its magnitude and does no harm).
    off = np.abs(np.linalg.norm(apply_calibration(raw, truth.offset, truth.matrix), axis=1) - 0.5)
    assert np.count_nonzero(off > 0.02) <= res.rejected <= bad.sum() + 10
    assert heading_ratio(truth, res.offset, res.matrix) < 1.05


def test_full_rotation_reaches_the_floor():
    truth, down, raw, _ = scenario(n=2000, seed=3)
    res = fit_calibration(down, raw)
    assert res.model == "full"
    assert heading_ratio(truth, res.offset, res.matrix) < 1.05


def test_tilts_within_30_deg_reach_the_floor_thanks_to_the_dip_constraint():
    truth, down, raw, _ = scenario("tilt30", n=2000, seed=4)
    res = fit_calibration(down, raw)
    assert heading_ratio(truth, res.offset, res.matrix) < 1.05
    # Magnitude alone is much worse on this partial coverage: the dip residual matters.
    qs_off = fit_calibration(down, raw, model="full", align="off", gyro=np.full((len(raw), 3), 10.0),
                             assess=False)
    assert heading_ratio(truth, qs_off.offset, qs_off.matrix) > heading_ratio(truth, res.offset, res.matrix) + 0.03


# ---------------------------------------------------------------- selection


def test_auto_uses_only_the_parameters_the_data_support():
    _, down, raw, _ = scenario(n=2000, seed=5, soft=np.eye(3))
    assert fit_calibration(down, raw, assess=False).model == "offset"
    _, down, raw, _ = scenario(n=2000, seed=5, offset=(0, 0, 0), soft=np.eye(3))
    assert fit_calibration(down, raw, assess=False).model == "none"
    _, down, raw, _ = scenario(n=2000, seed=5, soft=sim.soft_iron(0.1, 5))
    res = fit_calibration(down, raw, assess=False)
    assert res.model == "full" and not res.aligned
    assert any("alignment" in s and "not applied" in s for s in res.details["selection"])


def test_planar_data_get_2d_and_the_z_offset_from_the_tilts():
    soft = sim.soft_iron(0.05, 1, planar=True)
    truth, down, raw, _ = scenario("level", n=6000, seed=1, soft=soft)
    res = fit_calibration(down, raw)
    assert res.model == "2d"
    assert res.details["z_offset"] == "tilts"
    assert abs(res.offset[2] - truth.offset[2]) < 4 * res.details["z_sigma_g"] + 1e-3
    assert heading_ratio(truth, res.offset, res.matrix) < 1.5


def test_perfectly_level_data_need_the_inclination_for_the_z_offset():
    soft = sim.soft_iron(0.05, 2, planar=True)
    truth, down, raw, _ = scenario("flat", n=3000, seed=2, soft=soft, accel_noise=0.0005)
    res = fit_calibration(down, raw)
    assert res.model == "2d" and res.details["z_offset"] == "unobserved"
    assert any(r["code"] == "z-offset" and "--inclination" in r["text"] for r in res.quality["reasons"])
    known = fit_calibration(down, raw, inclination_deg=60.0)
    assert known.details["z_offset"] == "prior"
    assert abs(known.offset[2] - truth.offset[2]) < 0.02
    assert abs(res.offset[2] - truth.offset[2]) > 0.1     # held at 0: the true 0.12 G is not seen


def test_note_2d_is_the_application_notes_method():
    truth, down, raw, _ = scenario("flat", n=2000, seed=3, soft=sim.soft_iron(0.05, 3, planar=True),
                                   accel_noise=0.0)
    res = fit_calibration(down, raw, model="note-2d")
    assert res.model == "note-2d"
    # Level and z-down: the tilt-compensated field is the body field, so the offsets are mid-ranges.
    assert res.details["x_offset"] == pytest.approx(0.5 * (raw[:, 0].max() + raw[:, 0].min()), abs=2e-3)
    assert res.offset[2] == 0.0


def test_explicit_3d_model_on_level_data_is_refused_with_coverage():
    _, down, raw, _ = scenario("level", n=2000, seed=1)
    with pytest.raises(CalibrationRefused) as e:
        fit_calibration(down, raw, model="full")
    assert "coverage" in str(e.value)
    assert any("tilt the nose up and down" in r for r in e.value.reasons)


def test_a_short_turn_is_refused():
    rng = np.random.default_rng(0)
    n = 1500
    rot = Rotation.from_euler("ZYX", np.column_stack([rng.uniform(0, 25, n), rng.uniform(-3, 3, n),
                                                     rng.uniform(-3, 3, n)]), degrees=True)
    truth = sim.Truth(np.array([0.05, 0.02, 0.1]), np.eye(3), np.eye(3), 0.5, 60.0)
    down, raw, _ = sim.samples(rot, truth, rng)
    with pytest.raises(CalibrationRefused) as e:
        fit_calibration(down, raw)
    text = " ".join(e.value.reasons)
    assert "coverage" in text and "turn it through a full circle" in text


# ---------------------------------------------------------------- priors, units, scale


def test_field_prior_scales_the_calibrated_magnitude():
    _, down, raw, _ = scenario(n=1500, seed=6)
    res = fit_calibration(down, raw, field_strength=0.48, assess=False)
    mag = np.linalg.norm(apply_calibration(raw, res.offset, res.matrix), axis=1)
    assert np.median(mag) == pytest.approx(0.48, rel=2e-3)


def test_few_samples_still_determined_with_a_larger_uncertainty():
    truth, down, raw, _ = scenario(n=60, seed=7)
    small = fit_calibration(down, raw)
    _, d2, r2, _ = scenario(n=2000, seed=7)
    big = fit_calibration(d2, r2)
    assert heading_ratio(truth, small.offset, small.matrix) < 1.1
    assert small.details["heading_error_30deg_deg"] > 2 * big.details["heading_error_30deg_deg"]
    assert any(r["code"] == "few-samples" for r in small.quality["reasons"])


def test_streamed_algebraic_fit_does_not_depend_on_the_chunk_size(monkeypatch):
    _, _, raw, _ = scenario(n=3000, seed=8, outliers=0.03)
    whole = robust_algebraic_fit(raw, "full")
    import ecompass.fit.robust as robust

    monkeypatch.setattr(robust, "CHUNK", 257)
    chunked = robust_algebraic_fit(raw, "full")
    assert np.allclose(whole[0], chunked[0], atol=1e-9) and np.allclose(whole[1], chunked[1], atol=1e-9)


def test_thinned_large_input_matches_the_floor():
    truth, down, raw, _ = scenario(n=30_000, seed=9, outliers=0.05)
    res = fit_calibration(down, raw, assess=False)
    assert res.details["fit_samples"] < len(raw)
    assert res.samples == len(raw)
    assert heading_ratio(truth, res.offset, res.matrix) < 1.02
