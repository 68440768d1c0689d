"""Model-choice stability (issue 8): a margin on every held-out decision, the stability of the
choice, the runner-up's heading difference in the expected error, and no calibration that leaves
the dip spread worse than the raw readings."""
import numpy as np
import pytest

from ecompass.apply import apply_calibration
from ecompass.evaluate import heading_error
from ecompass.fit import CalibrationRefused, choice, fit_calibration
from ecompass.fit import simulate as sim
from ecompass.heading import heading_deg

from conftest import shared


def _losses(t_target, nb=60, seed=0):
    """Per-block losses of a simple and a richer model whose paired difference has t close to ``t_target``."""
    rng = np.random.default_rng(seed)
    simple = 10.0 + rng.normal(0, 0.5, nb)
    d = rng.normal(0, 1.0, nb)
    d = (d - d.mean()) / d.std(ddof=1)
    d = d * 1.0 + t_target / np.sqrt(nb)      # mean/se = t_target
    return simple, simple - d


def test_a_richer_model_that_only_just_passes_the_test_is_not_kept():
    simple, rich = _losses(3.0)
    from ecompass.fit import select

    ok, t, gain = select.better(simple, rich)
    assert ok and abs(t - 3.0) < 1e-6 and gain > select.MIN_GAIN      # the plain test says "better"
    kept, share = choice.pair(simple, rich)
    assert not kept and 0.5 < share < choice.KEEP_SHARE
    log = []
    chosen, stability, runner = choice.chain({"offset": simple, "diagonal": rich}, log)
    assert chosen == "offset" and runner == "diagonal"
    assert stability == pytest.approx(1 - share)
    assert "needs 90 %" in log[0] and "resamples" in log[0]


def test_a_clear_win_is_kept_and_stable():
    simple, rich = _losses(9.0)
    kept, share = choice.pair(simple, rich)
    assert kept and share == 1.0
    chosen, stability, runner = choice.chain({"offset": simple, "diagonal": rich}, [])
    assert chosen == "diagonal" and stability == 1.0 and runner is None


def test_the_bootstrap_is_reproducible():
    simple, rich = _losses(3.5)
    assert choice.pair(simple, rich) == choice.pair(simple.copy(), rich.copy())


def _broad01(step=7):
    from ecompass import pipeline

    norm, _ = pipeline.load_for_calibration(str(shared("broad/01_undisturbed_slow_rotation_A.csv")))
    return norm.down[::step], norm.mag[::step]


def test_broad01_marginal_offset_step_is_not_taken_and_the_choice_is_reported():
    d, m = _broad01()
    r = fit_calibration(d, m)
    sel = r.details["selection"]
    off = next(s for s in sel if s.startswith("offset against none"))
    # t = 3.2 passed the old single test (t > 2.5); the margin asks for 90 % of the resamples.
    assert "t = 3." in off and "not better beyond noise" in off
    mc = r.quality["model_choice"]
    assert [p["decision"] for p in mc["decisions"]] == ["model", "alignment"]
    assert all(0.0 <= p["stability"] <= 1.0 for p in mc["decisions"])
    line = next(s for s in r.quality["report_lines"] if s.startswith("model choice:"))
    assert "block-bootstrap resamples" in line


def test_expected_error_includes_the_runner_ups_heading_difference():
    """BROAD 32 (magnet segment excluded): `none` in most resamples, `diagonal` in the rest; the two
    calibrations' headings differ by degrees, which the expected error must carry."""
    from ecompass import pipeline

    norm, _ = pipeline.load_for_calibration(str(shared("broad/32_disturbed_attached_magnet_1cm.csv")))
    run = pipeline.calibrate(norm)
    res = run.fit
    mc = res.details["model_choice"]
    model = mc["decisions"][0]
    assert model["decision"] == "model" and model["chosen"] == res.model
    assert model["runner_up"] is not None and model["stability"] < 1.0
    # The runner-up fitted on its own gives headings that differ from the chosen one's by about the
    # recorded difference.
    d, m = norm.down[run.rows], norm.mag[run.rows]
    other = fit_calibration(d, m, model=model["runner_up"], align="off", assess=False)
    h_a = heading_deg(d, apply_calibration(m, res.offset, res.matrix))
    h_b = heading_deg(d, apply_calibration(m, other.offset, other.matrix))
    diff = heading_error(h_a, h_b, np.abs(d[:, 0]) < 0.85 * np.linalg.norm(d, axis=1))
    assert diff.rms_raw == pytest.approx(model["heading_difference_deg"], rel=0.3)
    need = np.sqrt(1 - model["stability"]) * model["heading_difference_deg"]
    assert need > 0.5
    assert res.details["heading_error_level_deg"] >= need - 1e-9
    assert res.quality["expected_heading_error_deg"]["level"] >= need - 1e-9
    assert any("and model choice" in s for s in res.quality["report_lines"])


def _level_turns_in_a_field_that_varies_with_heading(eps=0.05, seed=3):
    """A perfect sensor turned level where the field's strength (not its direction) changes with heading,
    as near a steel structure: the raw headings are right, a 2-D fit mistakes the change for hard iron."""
    rng = np.random.default_rng(seed)
    rot = sim.attitudes_level(3000, rng, max_tilt_deg=5.0)
    truth = sim.Truth(np.zeros(3), np.eye(3), np.eye(3), 0.5, 60.0)
    down, raw, _ = sim.samples(rot, truth, rng, mag_noise=0.001)
    raw = raw * (1 + eps * np.cos(np.arctan2(raw[:, 1], raw[:, 0])))[:, None]
    return down, raw, sim.true_heading_deg(rot)


def test_a_calibration_that_worsens_the_dip_spread_is_not_applied():
    down, raw, ref = _level_turns_in_a_field_that_varies_with_heading()
    e_raw = heading_error(heading_deg(down, raw), ref).rms
    r = fit_calibration(down, raw)
    assert r.model == "none"
    assert any("not applied: the raw readings are used" in s for s in r.details["selection"])
    e = heading_error(heading_deg(down, apply_calibration(raw, r.offset, r.matrix)), ref).rms
    assert e <= e_raw + 1e-6
    # The 2-D calibration that was not applied differs by degrees: the expected error carries it.
    fb = r.details["model_choice"]["decisions"][0]
    assert fb["decision"] == "fallback" and fb["heading_difference_deg"] > 1.0
    assert r.details["heading_error_level_deg"] >= fb["heading_difference_deg"] - 1e-9


def test_a_model_asked_for_that_worsens_the_dip_spread_is_refused():
    down, raw, _ = _level_turns_in_a_field_that_varies_with_heading()
    with pytest.raises(CalibrationRefused) as e:
        fit_calibration(down, raw, model="2d")
    text = str(e.value)
    assert "worse than the raw readings'" in text and "--model auto" in text
    assert "coverage" not in text
