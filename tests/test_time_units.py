"""A table's bare time column (t, time, timestamp) in ms or us is read as such, said, and overridable
(ecompass.io.time_units): read as seconds, the written t and the gyro's integration would be 1000x off."""
from importlib import resources

import numpy as np
import pytest

from ecompass import io
from ecompass.cli import main
from ecompass.errors import UserError
from ecompass.io import time_units
from ecompass.io.chunks import concat

DEMO = str(resources.files("ecompass").joinpath("data/broad_01_demo.csv"))


@pytest.mark.parametrize("step, unit", [(0.001, "s"), (0.056, "s"), (1.0, "s"), (1.99, "s"), (2.0, "ms"),
                                        (10.0, "ms"), (56.0, "ms"), (499.0, "ms"), (500.0, "us"),
                                        (4000.0, "us"), (1.9e6, "us"), (2e6, "ns"), (1e7, "ns")])
def test_the_step_decides_the_unit(step, unit):
    assert time_units.detect(step) == unit


def test_median_step_ignores_gaps_repeats_and_nan():
    t = np.array([0.0, 10.0, 10.0, np.nan, 20.0, 30.0, 5000.0, 5010.0])
    assert time_units.median_step(t) == 10.0
    assert time_units.median_step(np.array([1.0, 1.0, np.nan])) is None


def _copy(tmp_path, name, factor, header_t="t"):
    d = np.genfromtxt(DEMO, delimiter=",", names=True)
    a = np.array(d.tolist())
    a[:, 0] *= factor
    path = tmp_path / name
    names = [header_t] + list(d.dtype.names[1:])
    np.savetxt(path, a, delimiter=",", header=",".join(names), comments="", fmt="%.6f")
    return str(path)


@pytest.mark.parametrize("factor, unit, name", [(1e3, "ms", "t"), (1e6, "us", "timestamp")])
def test_a_bare_column_in_ms_or_us_is_read_in_seconds_and_said(tmp_path, factor, unit, name):
    ref = io.read(DEMO)
    rec = io.read(_copy(tmp_path, "c.csv", factor, name))
    assert np.allclose(rec.t, ref.t, rtol=0, atol=1e-9)
    note = rec.info["warnings"][0]
    assert note.startswith(f"time: column {name!r} steps by") and f"read as {unit} (17.86 Hz)" in note
    assert "--time-units" in note
    # Chunks: the first decides for the whole file, and their concatenation is the whole read.
    whole = concat(io.iter_chunks(str(tmp_path / "c.csv"), rows=500))
    assert np.array_equal(whole.t, rec.t)


def test_seconds_and_named_units_are_left_alone(tmp_path):
    rec = io.read(DEMO)
    assert "warnings" not in rec.info or not any(w.startswith("time:") for w in rec.info["warnings"])
    named = io.read(_copy(tmp_path, "n.csv", 1e3, "t_ms"))
    assert np.allclose(named.t, rec.t, atol=1e-9)
    assert not any(w.startswith("time:") for w in named.info.get("warnings", []))


def test_the_option_overrides_and_is_refused_where_the_time_is_not_a_bare_column(tmp_path):
    slow = io.read(_copy(tmp_path, "s.csv", 1e3), time_units="s")      # a 0.018 Hz logger, as the user says
    assert slow.t[1] == pytest.approx(56.0)
    forced = io.read(DEMO, time_units="ms")
    assert forced.t[1] == pytest.approx(56e-6) and "(--time-units ms)" in forced.info["warnings"][0]
    with pytest.raises(UserError, match="'t_ms' states its unit; drop --time-units"):
        io.read(_copy(tmp_path, "n.csv", 1e3, "t_ms"), time_units="us")
    six = tmp_path / "six.csv"
    np.savetxt(six, np.genfromtxt(DEMO, delimiter=",", skip_header=1)[:, 1:7], delimiter=",", fmt="%.6f")
    with pytest.raises(UserError, match=r"no time column \(give --rate HZ\); drop --time-units"):
        io.read(str(six), time_units="ms")


def test_heading_of_a_millisecond_copy_is_the_seconds_one_byte_for_byte(tmp_path, capsys):
    ms = _copy(tmp_path, "ms.csv", 1e3)
    for extra in ([], ["--fusion", "off"]):
        a, b = tmp_path / "a.csv", tmp_path / "b.csv"
        assert main(["heading", DEMO, "-o", str(a), *extra]) == 0
        capsys.readouterr()
        assert main(["heading", ms, "-o", str(b), *extra]) == 0
        assert any("read as ms" in ln for ln in capsys.readouterr().err.splitlines())
        assert a.read_bytes() == b.read_bytes()
    # Read as seconds, as the user insists, the gyro cannot match the rotation: refused, not fused wrongly.
    assert main(["heading", ms, "--time-units", "s", "-o", str(tmp_path / "c.csv")]) == 2
