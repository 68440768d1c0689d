"""Start-up: `ecompass --help` builds every command's parser without loading the heavy libraries."""
import subprocess
import sys

import numpy as np

HEAVY = ("numpy", "scipy", "pyarrow", "polars", "matplotlib", "pyulog", "rosbags", "plotly", "pymavlink", "vqf")


def _modules_after(code: str) -> set:
    r = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sys.modules))"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return set(r.stdout.split())


def test_help_loads_no_heavy_library():
    mods = _modules_after("from ecompass.cli import build_parser\nbuild_parser().format_help()")
    assert not {m for m in mods if m.split(".")[0] in HEAVY}


def test_each_command_help_runs_and_export_lists_its_formats():
    from ecompass.cli import COMMANDS

    for cmd in COMMANDS:
        r = subprocess.run([sys.executable, "-m", "ecompass", cmd, "--help"], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0 and "usage: ecompass " + cmd in r.stdout, (cmd, r.stderr)
        if cmd == "export":
            assert "px4-params" in r.stdout and "CAL_MAGn_" in r.stdout


def test_lazy_names_are_the_library_names():
    from ecompass import export, fit, heading_run, names

    assert fit.MODELS == names.MODELS and fit.ALIGN == names.ALIGN
    assert heading_run.FUSION_CHOICES == names.FUSION_CHOICES
    assert export.TARGETS == names.EXPORT_TARGETS


def test_inspect_of_a_small_csv_loads_only_numpy(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text("t,ax,ay,az,mx,my,mz\n" + "".join(f"{i},0,0,-1,0.2,0.{i % 7},0.4\n" for i in range(200)))
    mods = _modules_after(f"from ecompass.cli import main\nmain(['inspect', {str(p)!r}])")
    # numpy's own reader parses a small table: pyarrow's import alone would cost more.
    assert {m.split(".")[0] for m in mods} & set(HEAVY) == {"numpy"}
    # A row numpy does not take (an empty field) goes to pyarrow, with its missing values.
    q = tmp_path / "m.csv"
    q.write_text(p.read_text().replace("\n5,0,0,-1,", "\n5,0,,-1,", 1))
    other = _modules_after(f"from ecompass.cli import main\nmain(['inspect', {str(q)!r}])")
    assert {m.split(".")[0] for m in other} & set(HEAVY) == {"numpy", "pyarrow"}
    # The fit's package loads its parts on first use: inspect takes fit.static alone.
    assert {m for m in mods if m.startswith("ecompass.fit.")} == {"ecompass.fit.static"}
    assert "tempfile" not in mods
    # Nor what it never uses: numpy.ma (np.median, np.unique, np.percentile), pyarrow's dead cloudpickle
    # import, pathlib.
    assert not {"cloudpickle", "pathlib", "numpy.ma"} & mods


def test_fit_package_names_load_on_first_use():
    mods = _modules_after("import ecompass.fit as f\nassert callable(f.fit_calibration)\n"
                          "from ecompass.fit import CalibrationRefused, MAX_FIT\nassert 'MODELS' in dir(f)")
    assert {"ecompass.fit.engine", "ecompass.fit.result", "ecompass.fit.samples"} <= mods
    import pytest

    import ecompass.fit as f
    with pytest.raises(AttributeError):
        f.no_such_name


def test_heading_of_a_csv_without_a_gyro_loads_no_numpy_ma(tmp_path):
    # check_own_axes' row pick (np.unique) and inspect's percentiles loaded numpy.ma for nothing.
    rng = np.random.default_rng(0)
    m = rng.normal(size=(400, 3))
    p = tmp_path / "s.csv"
    p.write_text("t,ax,ay,az,mx,my,mz\n" + "".join(f"{i / 100},0,0,-1,{a:.4f},{b:.4f},{c:.4f}\n"
                                                     for i, (a, b, c) in enumerate(0.3 * m + [0.1, 0, 0.3])))
    out = tmp_path / "h.csv"
    mods = _modules_after(f"from ecompass.cli import main\nmain(['heading', {str(p)!r}, '-o', {str(out)!r}])")
    assert out.exists() and "numpy" in mods and "numpy.ma" not in mods
