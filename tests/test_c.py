"""The C library against Python.

``make test-c`` builds c/ with CMake and runs its test program on the
committed vectors. Here: the committed vectors and header are what Python
writes now, and the same C test program, compiled against a header exported
from a different calibration, agrees with Python's float64 heading on
vectors made for that calibration.
"""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from ecompass.calfile import Calibration
from ecompass.conventions import Conventions
from ecompass.export import vectors
from ecompass.export.c_header import axis_codes

ROOT = Path(__file__).resolve().parents[1]
C = ROOT / "c"
FLAGS = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-Wpedantic"]
LIB_FLAGS = FLAGS + ["-Wshadow", "-Wconversion", "-Wdouble-promotion"]


def test_committed_vectors_match_python():
    assert vectors.check(str(C / "tests")) == [], "run: python -m ecompass.export.vectors --out c/tests"


def test_vectors_cover_the_edge_cases():
    rows = {r[0]: r for r in vectors.vectors()}
    h = {k: r[vectors.COLUMNS.index("heading_deg")] for k, r in rows.items()}
    roll = {k: r[vectors.COLUMNS.index("roll_deg")] for k, r in rows.items()}
    pitch = {k: r[vectors.COLUMNS.index("pitch_deg")] for k, r in rows.items()}
    assert h["wrap_359.995"] > 359.99 and h["wrap_0.005"] < 0.01
    assert abs(roll["bank_+90"] - 90) < 1e-9 and abs(roll["bank_-90"] + 90) < 1e-9
    assert abs(pitch["pitch_+89.9"] - 89.9) < 1e-9 and np.isfinite(h["pitch_+89.9"])
    assert np.isnan(h["zero_accel"]) and np.isnan(roll["zero_accel"]) and np.isnan(h["zero_field"])
    assert {r[1] for r in rows.values()} == {"gravity", "specific-force"}
    assert {r[2] for r in rows.values()} == {"z-down", "z-up"}


def test_axis_codes():
    assert axis_codes("x,y,z") == [1, 2, 3]
    assert axis_codes("y,x,-z") == [2, 1, -3]
    assert axis_codes("-z,x,-y") == [-3, 1, -2]


def _compiler():
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if not cc:
        pytest.skip("no C compiler")
    return cc


def _build(cc, include: Path, out: Path) -> Path:
    objs = []
    for src in sorted((C / "src").glob("*.c")):
        obj = out / (src.stem + ".o")
        subprocess.run([cc, *LIB_FLAGS, "-I", str(C / "include"), "-c", str(src), "-o", str(obj)],
                       check=True, capture_output=True, text=True)
        objs.append(str(obj))
    exe = out / "ecompass_tests"
    # A quoted #include looks beside the source first: compile a copy that
    # sits with the header it is meant to use.
    src = include / "test_vectors.c"
    if src.resolve() != (C / "tests" / "test_vectors.c").resolve():
        shutil.copy(C / "tests" / "test_vectors.c", src)
    subprocess.run([cc, *FLAGS, "-I", str(include), "-I", str(C / "include"), str(src),
                    *objs, "-lm", "-o", str(exe)], check=True, capture_output=True, text=True)
    return exe


def test_c_library_with_another_exported_header_matches_python(tmp_path):
    cc = _compiler()
    rng = np.random.default_rng(11)
    a = np.eye(3) + 0.2 * rng.normal(size=(3, 3))
    m = Rotation.from_rotvec([0.03, -0.02, 0.05]).as_matrix() @ (a @ a.T)
    cal = Calibration(offset=np.array([-0.2, 0.4, 0.15]), matrix=m, model="full",
                      conventions=Conventions(accel_convention="gravity", mag_units="gauss",
                                              accel_axes="-y,-x,-z", mag_axes="z,-y,x"),
                      field_strength=0.5, residual_pct=0.0, samples=0)
    (tmp_path / vectors.HEADER_NAME).write_text(vectors.header_text(cal))
    (tmp_path / vectors.CSV_NAME).write_text(vectors.csv_text(vectors.vectors(cal)))
    exe = _build(cc, tmp_path, tmp_path)
    run = subprocess.run([str(exe), str(tmp_path / vectors.CSV_NAME)], capture_output=True, text=True)
    last = run.stdout.strip().splitlines()[-1]
    assert run.returncode == 0, run.stdout
    assert last.endswith(" passed, 0 failed") and int(last.split()[0]) > 200


def test_c_test_program_fails_on_wrong_expectations(tmp_path):
    """The C check can fail: a heading off by 0.02 deg is reported."""
    cc = _compiler()
    rows = vectors.vectors()
    k = vectors.COLUMNS.index("heading_deg")
    rows[0][k] = (rows[0][k] + 0.02) % 360.0
    (tmp_path / vectors.CSV_NAME).write_text(vectors.csv_text(rows))
    exe = _build(cc, C / "tests", tmp_path)
    run = subprocess.run([str(exe), str(tmp_path / vectors.CSV_NAME)], capture_output=True, text=True)
    assert run.returncode == 1
    assert "FAIL level_0 heading" in run.stdout and run.stdout.strip().endswith(" passed, 2 failed")
