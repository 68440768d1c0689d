"""Motor interference: the fit recovers known COMPASS_MOT values, and the exports apply in ArduPilot's and
PX4's own equations (tested both ways, as the other exports are)."""
from __future__ import annotations

import json
import re
from datetime import datetime, timezone

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass import calfile
from ecompass.calfile import Calibration
from ecompass.cli import main
from ecompass.conventions import Conventions, format_axes, signed_permutations
from ecompass.errors import UserError
from ecompass.export import ardupilot, export, px4
from ecompass.export.common import gauss_per_unit
from ecompass.fit import simulate as sim
from ecompass.fit.motor import MotorFit, MotorRefused, apply_motor, fit_motor

AXES = [format_axes(p) for p in signed_permutations()]


def _flight(seed, k, kind="current", n=1500):
    rng = np.random.default_rng(seed)
    truth = sim.Truth(np.array([0.08, -0.05, 0.12]), sim.soft_iron(0.05, seed), np.eye(3), 0.5, 60.0)
    rot = sim.attitudes_tilt(n, rng, 40.0)
    down, raw, _ = sim.samples(rot, truth, rng)
    s = np.linspace(0, 1, n)
    u = 15 + 12 * np.sin(2 * np.pi * 7.3 * s) + rng.normal(0, 1, n)
    if kind == "throttle":
        u = np.clip(u / 40.0, 0, 1)
    return down, raw + np.outer(u, k), u, truth


@pytest.mark.parametrize("seed,kind", [(1, "current"), (2, "current"), (3, "throttle")])
def test_known_interference_is_recovered_within_its_uncertainty(seed, kind):
    k = np.array([0.0015, -0.0009, 0.0022]) * (40.0 if kind == "throttle" else 1.0)
    down, raw, u, truth = _flight(seed, k, kind)
    # Start from the true static calibration, as a first pass would give: the joint fit refines it.
    f = fit_motor(down, raw, u, kind, truth.offset, truth.matrix, truth.field, "full")
    z = (f.coefficients - k) / f.sigma
    assert np.all(np.abs(z) < 3.5), (f.coefficients, k, f.sigma)
    assert np.all(f.sigma < 0.05 * np.abs(k).max())          # determined, not just consistent
    assert np.allclose(f.offset, truth.offset, atol=0.005)
    assert f.residual_after_pct < f.residual_before_pct
    # The corrected field is the true field's magnitude again.
    m = apply_motor(raw, u, f.offset, f.matrix, f.coefficients)
    assert np.std(np.linalg.norm(m, axis=1)) < 0.004


def test_a_steady_current_is_refused_with_the_reason():
    down, raw, u, truth = _flight(4, np.array([0.001, 0, 0]))
    with pytest.raises(MotorRefused, match="cannot be told from hard iron"):
        fit_motor(down, raw, np.full(len(u), 12.0), "current", truth.offset, truth.matrix, truth.field)


def test_no_interference_is_said_so():
    down, raw, u, truth = _flight(5, np.zeros(3))
    f = fit_motor(down, raw, u, "current", truth.offset, truth.matrix, truth.field, "offset")
    assert np.all(np.abs(f.coefficients) < 4 * f.sigma)
    assert any("no interference is detected" in n for n in f.notes)


def test_interference_and_heading_error_known_answers():
    # 1 mG/A along x at 30 A is 30 mG horizontal; field 0.5 G at 60 deg dip -> H = 0.25 G.
    f = MotorFit("current", np.array([0.001, 0.0, 0.0]), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3),
                 np.eye(3), 0.5, 60.0, 100, 0.0, 40.0, 30.0, 1.0, 0.5, "offset")
    assert f.heading_error_deg() == pytest.approx(np.degrees(np.arcsin(0.030 / 0.25)), rel=1e-12)
    assert f.interference_pct() == pytest.approx(100 * 0.040 / 0.5, rel=1e-12)
    # A vertical interference does not turn a level heading.
    f.coefficients = np.array([0.0, 0.0, 0.002])
    assert f.heading_error_deg() == 0.0


# ---------------------------------------------------------------- exports

def _cal(rng, kind, mag_axes="x,y,z"):
    a = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
    m = a @ a.T
    k = rng.normal(size=3) * (0.002 if kind == "current" else 0.08)
    extra = {"motor": {"kind": kind, "k_gauss_per_unit": k.tolist()}}
    return Calibration(offset=rng.normal(size=3) * 0.1, matrix=m, model="full",
                       conventions=Conventions(mag_axes=mag_axes), field_strength=0.5, residual_pct=0.3,
                       samples=100, extra=extra, created="2026-01-01T00:00:00Z", tool="test"), k


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), kind=st.sampled_from(["current", "throttle"]),
       mag_axes=st.sampled_from(AXES), axes=st.sampled_from(["body", "sensor"]))
def test_exports_apply_in_the_targets_own_equations(seed, kind, mag_axes, axes):
    rng = np.random.default_rng(seed)
    cal, k = _cal(rng, kind, mag_axes)
    raw = rng.normal(size=(40, 3)) * 0.6
    u = rng.uniform(0, 60 if kind == "current" else 1, 40)
    want = apply_motor(raw, u, cal.offset, cal.matrix, k)
    # ArduPilot: D scale (raw + OFS) + COMPASS_MOT u, milligauss.
    out = export(cal, "ardupilot-params", axes=axes)
    nums = ardupilot.parse(out.text)
    assert nums["COMPASS_MOTCT"] == {"throttle": 1, "current": 2}[kind]
    p = out.axes_map
    got = ardupilot.apply_target(nums, raw @ p * 1000.0, u) @ p.T / 1000.0
    assert np.max(np.abs(got - want)) < 1e-9
    # PX4: S ((raw + power COMP) - OFF), Gauss, power = current in kA or throttle.
    out = export(cal, "px4-params", axes=axes)
    nums = px4.parse(out.text)
    assert nums["CAL_MAG_COMP_TYP"] == {"throttle": 1, "current": 2}[kind]
    p = out.axes_map
    power = u / 1000.0 if kind == "current" else u
    got = px4.apply_target(nums, raw @ p / gauss_per_unit(out.units), power) @ p.T
    assert np.max(np.abs(got - want)) < 1e-9


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), kind=st.sampled_from(["current", "throttle"]),
       mag_axes=st.sampled_from(AXES), instance=st.integers(0, 2))
def test_export_numbers_read_back_give_the_interference(seed, kind, mag_axes, instance):
    rng = np.random.default_rng(seed)
    cal, k = _cal(rng, kind, mag_axes)
    out = export(cal, "ardupilot-params", instance=instance)
    got_kind, got_k = ardupilot.motor_from_numbers(ardupilot.parse(out.text))
    assert got_kind == kind and np.allclose(out.axes_map @ got_k, k, rtol=0, atol=1e-12)
    out = export(cal, "px4-params", instance=instance)
    got_kind, got_k = px4.motor_from_numbers(px4.parse(out.text))
    assert got_kind == kind and np.allclose(out.axes_map @ got_k, k, rtol=0, atol=1e-12)


def test_export_known_answers_units_and_sign():
    cal = Calibration(offset=np.zeros(3), matrix=np.eye(3), model="offset", conventions=Conventions(),
                      field_strength=0.5, residual_pct=0.1, samples=10,
                      extra={"motor": {"kind": "current", "k_gauss_per_unit": [0.001, 0.0, -0.002]}})
    a = export(cal, "ardupilot-params", instance=1).numbers
    # 1 mG/A more field on x: ArduPilot adds -1 mG per amp to cancel it.
    assert a["COMPASS_MOTCT"] == 2 and a["COMPASS_MOT2_X"] == pytest.approx(-1.0) and \
        a["COMPASS_MOT2_Z"] == pytest.approx(2.0)
    p = export(cal, "px4-params", instance=2).numbers
    # PX4: G per kA, added to the raw field.
    assert p["CAL_MAG_COMP_TYP"] == 2 and p["CAL_MAG2_XCOMP"] == pytest.approx(-1.0) and \
        p["CAL_MAG2_ZCOMP"] == pytest.approx(2.0)
    cal.extra["motor"] = {"kind": "throttle", "k_gauss_per_unit": [0.05, 0.0, 0.0]}
    assert export(cal, "ardupilot-params").numbers["COMPASS_MOT_X"] == pytest.approx(-50.0)
    assert export(cal, "px4-params").numbers["CAL_MAG0_XCOMP"] == pytest.approx(-0.05)
    assert "CAL_MAG_COMP_TYP\t1\t6" in export(cal, "px4-params").text      # an INT32 parameter
    # Without a motor fit nothing motor-related is written.
    cal.extra = {}
    assert not any("MOT" in k for k in export(cal, "ardupilot-params").numbers)
    assert not any("COMP" in k for k in export(cal, "px4-params").numbers)


# ---------------------------------------------------------------- end to end on written logs

def _spec(fmt, **kw):
    from fleet_logs import LogSpec

    a = np.array([[1.05, 0.02, 0.0], [0.02, 0.97, 0.01], [0.0, 0.01, 1.0]])
    b = np.array([0.08, -0.05, 0.12])
    base = dict(name="flight_" + fmt, fmt=fmt, vehicle="4242", system_id=3, lat=47.4, lon=8.5, alt_m=450.0,
                when=datetime(2026, 5, 3, 10, 0, tzinfo=timezone.utc), offset=b, soft=a,
                k=np.array([0.002, -0.001, 0.003]), onboard_offset=b, onboard_soft=np.linalg.inv(a), n=800, seed=1)
    base.update(kw)
    return LogSpec(**base)


@pytest.mark.parametrize("fmt", ["dataflash", "ulog"])
def test_calibrate_motor_on_a_log_recovers_compass_mot(tmp_path, capsys, fmt):
    pytest.importorskip("pyulog")
    pytest.importorskip("pymavlink")
    from fleet_logs import write_log

    spec = _spec(fmt)
    log = write_log(spec, tmp_path)
    cal = tmp_path / "cal.json"
    raw = ["--ardupilot-raw"] if fmt == "dataflash" else ["--mag-topic", "sensor_mag"]
    assert main(["calibrate", log, "--motor", "current", "-o", str(cal)] + raw) == 0
    out = capsys.readouterr().out
    assert "motor (current): k = [" in out and "heading error up to" in out
    m = json.loads(cal.read_text())["details"]["motor"]
    k, s = np.array(m["k_gauss_per_unit"]), np.array(m["k_sigma_gauss_per_unit"])
    assert np.all(np.abs(k - spec.k) < 3.5 * s), (k, s)
    par = tmp_path / "mot.param"
    assert main(["export", str(cal), "--to", "ardupilot-params", "-o", str(par)]) == 0
    nums = ardupilot.parse(par.read_text())
    kind, k_back = ardupilot.motor_from_numbers(nums)
    assert kind == "current" and np.allclose(k_back, k, atol=1e-12)


def test_motor_without_battery_messages_is_one_line(tmp_path, capsys):
    pytest.importorskip("pymavlink")
    from fleet_logs import write_log

    log = write_log(_spec("dataflash", battery=False, n=200), tmp_path)
    assert main(["calibrate", log, "--motor", "current", "-o", str(tmp_path / "c.json")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and log in err and "no battery current" in err and "--motor throttle" in err
    assert not (tmp_path / "c.json").exists()


def test_hover_heading_error_known_answers():
    """asin(|M k u_h| / H) at hover, level; 180 deg once the interference outgrows the horizontal field."""
    from ecompass.fit.motor import MotorFit

    def fit(k):
        # Field 0.5 G at 60 deg inclination: H = 0.25 G; hover 20 A.
        return MotorFit("current", np.array(k, float), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), np.eye(3),
                        0.5, 60.0, 100, 0.0, 30.0, 20.0, 1.0, 0.5, "offset")

    assert fit([0.25 * 0.5 / 20, 0.0, 0.01]).heading_error_deg() == pytest.approx(30.0)   # z does not turn it
    assert fit([0.0, 0.25 * 0.999 / 20, 0.0]).heading_error_deg() == pytest.approx(np.degrees(np.arcsin(0.999)))
    assert fit([0.0, 0.25 * 1.5 / 20, 0.0]).heading_error_deg() == 180.0
    assert fit([0.0, 0.0, 0.0]).heading_error_deg() == 0.0


# ---------------------------------------------------------------- which battery; ArduPilot's per-motor compensation

@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), mag_axes=st.sampled_from(AXES), axes=st.sampled_from(["body", "sensor"]),
       battery=st.sampled_from([None, 0, 1]))
def test_px4_current_of_battery_1_is_comp_typ_3_both_ways(seed, mag_axes, axes, battery):
    rng = np.random.default_rng(seed)
    cal, k = _cal(rng, "current", mag_axes)
    if battery is not None:
        cal.extra["motor"]["battery"] = battery
    raw = rng.normal(size=(40, 3)) * 0.6
    u = rng.uniform(0, 60, 40)                   # the current of that battery, A
    want = apply_motor(raw, u, cal.offset, cal.matrix, k)
    out = export(cal, "px4-params", axes=axes)
    nums = px4.parse(out.text)
    assert nums["CAL_MAG_COMP_TYP"] == (3 if battery == 1 else 2)
    assert f"CAL_MAG_COMP_TYP\t{3 if battery == 1 else 2}\t6" in out.text
    p = out.axes_map
    got = px4.apply_target(nums, raw @ p / gauss_per_unit(out.units), u / 1000.0) @ p.T
    assert np.max(np.abs(got - want)) < 1e-9
    kind, k_back = px4.motor_from_numbers(nums)
    assert kind == "current" and np.allclose(p @ k_back, k, rtol=0, atol=1e-12)
    assert px4.battery_from_numbers(nums) == (1 if battery == 1 else 0)


def test_a_battery_the_target_cannot_select_is_refused_in_one_line(tmp_path, capsys):
    rng = np.random.default_rng(5)
    cal, _ = _cal(rng, "current")
    cal.extra["motor"].update(battery=1, source="battery_status[1].current_a")
    with pytest.raises(UserError) as e:
        export(cal, "ardupilot-params")
    msg = str(e.value)
    assert "first battery monitor" in msg and "battery 1" in msg and "--battery 0" in msg and "\n" not in msg
    cal.extra["motor"]["battery"] = 2
    with pytest.raises(UserError) as e:
        export(cal, "px4-params")
    assert "instance 0 or 1" in str(e.value) and "battery 2" in str(e.value)
    cal.extra["motor"].update(kind="throttle", battery=1)
    with pytest.raises(UserError, match="details.motor.battery"):
        export(cal, "px4-params")


def test_ardupilot_per_motor_compensation_is_switched_off_and_not_read():
    rng = np.random.default_rng(9)
    cal, k = _cal(rng, "current")
    out = export(cal, "ardupilot-params")
    nums = ardupilot.parse(out.text)
    # The first compass: COMPASS_PMOT_EN 0, or ArduPilot would use its per-motor terms instead of COMPASS_MOT.
    assert nums["COMPASS_PMOT_EN"] == 0 and "\nCOMPASS_PMOT_EN,0\n" in out.text
    assert not any(re.fullmatch(r"COMPASS_PMOT\d_[XYZ]", n) for n in nums)
    assert "COMPASS_PMOT_EN" not in export(cal, "ardupilot-params", instance=1).numbers   # compass 1 only
    raw = rng.normal(size=(20, 3)) * 600.0
    u = rng.uniform(0, 60, 20)
    with_mot = ardupilot.apply_target(nums, raw, u)
    # On a vehicle with COMPASS_PMOT_EN 1 ArduPilot drops COMPASS_MOT for the first compass ...
    on = dict(nums, COMPASS_PMOT_EN=1.0)
    assert np.allclose(ardupilot.apply_target(on, raw, u), ardupilot.apply_target(nums, raw))
    assert not np.allclose(ardupilot.apply_target(on, raw, u), with_mot)
    # ... whose per-motor terms need each motor's output, which ecompass does not fit: refused, not guessed.
    with pytest.raises(ValueError):
        ardupilot.apply_target(dict(on, COMPASS_PMOT1_X=12.0), raw, u)
    with pytest.raises(UserError) as e:
        ardupilot.motor_from_numbers(on)
    assert "COMPASS_PMOT_EN is 1" in str(e.value) and "each motor's output" in str(e.value)
    # A second compass is not corrected per motor: COMPASS_MOT2 still reads back.
    two = ardupilot.parse(export(cal, "ardupilot-params", instance=1).text)
    assert ardupilot.motor_from_numbers(dict(two, COMPASS_PMOT_EN=1.0))[0] == "current"


@pytest.mark.parametrize("fmt", ["ulog", "dataflash"])
def test_calibrate_on_the_second_battery_exports_comp_typ_3(tmp_path, capsys, fmt):
    pytest.importorskip("pyulog")
    pytest.importorskip("pymavlink")
    from fleet_logs import write_log

    log = write_log(_spec(fmt, battery_instance=1), tmp_path)
    raw = ["--ardupilot-raw"] if fmt == "dataflash" else ["--mag-topic", "sensor_mag"]
    cal = tmp_path / "cal.json"
    assert main(["calibrate", log, "--motor", "current", "-o", str(cal)] + raw) == 0
    err = capsys.readouterr().err
    assert "instance 1" in err and "--battery" in err                  # what was detected, and the override
    m = json.loads(cal.read_text())["details"]["motor"]
    assert m["battery"] == 1 and ("[1]" in m["source"] or "Inst=1" in m["source"])
    par = tmp_path / "mag.params"
    assert main(["export", str(cal), "--to", "px4-params", "-o", str(par)]) == 0
    nums = px4.parse(par.read_text())
    assert nums["CAL_MAG_COMP_TYP"] == 3 and px4.battery_from_numbers(nums) == 1
    p = export(calfile.from_dict(json.loads(cal.read_text())), "px4-params").axes_map
    assert np.allclose(p @ px4.motor_from_numbers(nums)[1], m["k_gauss_per_unit"], atol=1e-12)
    capsys.readouterr()
    assert main(["export", str(cal), "--to", "ardupilot-params", "-o", str(tmp_path / "m.param")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "first battery monitor" in err
    # A battery that is not in the log: one line naming the ones that are.
    assert main(["calibrate", log, "--motor", "current", "--battery", "0", "-o", str(tmp_path / "c0.json")]
                + raw) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--battery 0" in err and log in err and "1" in err
    assert main(["calibrate", log, "--motor", "throttle", "--battery", "1", "-o", str(tmp_path / "c1.json")]
                + raw) == 2
    assert "--motor current only" in capsys.readouterr().err
