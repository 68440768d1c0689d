"""A time column read in the wrong unit, with a gyro, is refused by the rotation, not the duration
(ecompass.gyro_conventions.rotation_scale_by_rows): read 1000x too short, no window of 0.5 s exists and the
gyro integrates 1000x too little, so every row was fused, flagged disturbed, with exit 0."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass import gyro_conventions as gc
from ecompass.cli import main
from ecompass.io import time_units

from conftest import shared

BROAD01 = "broad/01_undisturbed_slow_rotation_A"


def _heading(capsys, *args):
    rc = main(["heading", *map(str, args)])
    return rc, capsys.readouterr().err


@pytest.mark.parametrize("unit, factor", [("ms", "1067"), ("us", "1.067e+06")])
def test_a_wrong_time_unit_on_broad_with_its_gyro_is_refused_naming_the_option(tmp_path, capsys, unit, factor):
    data, gyr = shared(BROAD01 + ".csv"), shared(BROAD01 + "_gyr.csv")
    out = tmp_path / "h.csv"
    rc, err = _heading(capsys, data, "--gyro", gyr, "--time-units", unit, "-o", out)
    assert rc == 2 and not out.exists()
    last = err.strip().splitlines()[-1]
    assert f"--time-units {unit} disagrees with the data" in last
    assert f"integrates {factor} times less rotation than the accelerometer and magnetometer" in last
    assert "fits s (median step 0.0035, 285.7 Hz); give --time-units s" in last
    assert "Traceback" not in err


def _one_khz_ms(tmp_path, seconds=(30.0, 110.0)):
    """BROAD 01 resampled at 1 kHz over ``seconds``, its time in integer milliseconds, gyro beside it."""
    d = np.loadtxt(shared(BROAD01 + ".csv"), delimiter=",", skiprows=1)
    g = np.loadtxt(shared(BROAD01 + "_gyr.csv"), delimiter=",", skiprows=1)
    tn = np.arange(seconds[0], seconds[1], 0.001)
    cols = [np.interp(tn, d[:, 0], d[:, j]) for j in range(1, 7)] + [np.interp(tn, g[:, 0], g[:, j])
                                                                      for j in range(1, 4)]
    path = tmp_path / "ms.csv"
    np.savetxt(path, np.column_stack([np.round((tn - tn[0]) * 1000)] + cols), delimiter=",", comments="",
               header="t,ax,ay,az,mx,my,mz,gx,gy,gz", fmt=["%d"] + ["%.6f"] * 9)
    return path


def test_right_ms_at_1khz_passes_and_the_same_read_as_seconds_is_refused(tmp_path, capsys):
    path = _one_khz_ms(tmp_path)
    out = tmp_path / "h.csv"
    rc, err = _heading(capsys, path, "--time-units", "ms", "-o", out)
    assert rc == 0, err
    t = np.loadtxt(out, delimiter=",", skiprows=1, usecols=0)
    assert t[1] - t[0] == pytest.approx(0.001)
    # A step of 1 is read as seconds (1 Hz) by default: the rotation says ms.
    rc, err = _heading(capsys, path, "-o", tmp_path / "h2.csv")
    assert rc == 2 and not (tmp_path / "h2.csv").exists()
    last = err.strip().splitlines()[-1]
    assert "time: column 't' was read as s (median step 1, 1 Hz)" in last
    assert "times more rotation" in last and "fits ms (median step 1, 1000 Hz); give --time-units ms" in last


def test_a_gyro_table_in_the_data_files_unit_is_read_in_it(tmp_path, capsys):
    # The data and its sidecar both in ms: the sidecar's bare t is read as the data's (it was read as s and
    # refused as "another recording").
    path = _one_khz_ms(tmp_path, (30.0, 70.0))
    a = np.loadtxt(path, delimiter=",", skiprows=1)
    data, gyr = tmp_path / "d.csv", tmp_path / "d_gyr.csv"
    np.savetxt(data, a[:, :7], delimiter=",", comments="", header="t,ax,ay,az,mx,my,mz", fmt="%.6f")
    np.savetxt(gyr, a[:, [0, 7, 8, 9]], delimiter=",", comments="", header="t,gx,gy,gz", fmt="%.6f")
    rc, err = _heading(capsys, data, "--gyro", gyr, "--time-units", "ms", "-o", tmp_path / "h.csv")
    assert rc == 0, err
    # A sidecar whose times are the data's in another unit throughout is said to be that, not another log.
    np.savetxt(gyr, np.column_stack([a[:, 0] / 1000, a[:, 7:10]]), delimiter=",", comments="",
               header="t,gx,gy,gz", fmt="%.6f")
    rc, err = _heading(capsys, data, "--gyro", gyr, "--time-units", "ms", "-o", tmp_path / "h.csv")
    assert rc == 2
    assert "the two files disagree on time by a factor of 0.001 throughout" in err
    assert "give the unit in both headers (t_ms, t_us)" in err


@pytest.mark.parametrize("scale, ts, expect", [
    (1.0, 0.0035, (1.0, "rad/s")), (np.pi / 180, 0.0035, (1.0, "deg/s")),
    (1000.0, 3.5e-6, (1e3, "rad/s")), (1e-3, 1.0, (1e-3, "rad/s")), (np.pi / 180 * 1e-3, 1.0, (1e-3, "deg/s")),
    # 285 kHz is no IMU's rate: a factor 1e-3 at 285 Hz is the gyro's scale (mdps?), not the times.
    (1e-3 * np.pi / 180, 0.0035, (1.0, "deg/s"))])
def test_time_factor_known_answers(scale, ts, expect):
    off, f, u = gc.time_factor(scale, ts)
    assert (f, u) == expect


@settings(max_examples=60, deadline=None)
@given(f=st.sampled_from(gc.TIME_FACTORS + (1.0,)), unit=st.sampled_from(sorted(gc.UNITS)),
       rate=st.floats(1.0, 5000.0), noise=st.floats(0.7, 1.4))
def test_time_factor_recovers_a_factor_of_1000_at_any_plausible_rate(f, unit, rate, noise):
    ts = 1.0 / (rate * f)           # the step as read when the true rate is `rate`
    off, got_f, got_u = gc.time_factor(gc.UNITS[unit] * f * noise, ts)
    assert (got_f, got_u) == (f, unit) and off <= np.log(1.5)


def test_the_refusal_names_what_was_read_and_what_fits():
    info = {"column": "time", "step": 10.0, "detected": "ms", "unit": "s", "given": True}
    text = time_units.wrong_time_text(info, 1e-3, 10.0, "EVIDENCE")
    assert text.startswith("--time-units s disagrees with the data: EVIDENCE: the column 'time' fits ms")
    assert "100 Hz); give --time-units ms (or leave it out to detect)" in text
    own = time_units.wrong_time_text(None, 1e3, 1e-5, "EVIDENCE")
    assert own.startswith("the times disagree with the sensors: EVIDENCE") and "1000 times too short" in own
