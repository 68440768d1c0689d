"""Shared test vectors for the C library, computed by the Python package in float64.

``python -m ecompass.export.vectors --out c/tests`` writes

- ``vectors.csv``: raw accelerometer and magnetometer readings (as the
  sensor reports them, before the axis maps) with the calibrated field,
  heading, roll and pitch that ecompass computes from them;
- ``ecompass_calibration.h``: the calibration, exported with
  ``ecompass export --to c-header``; the C test includes it.

``--check`` compares the files on disk with what this module writes now.
The rows cover random attitudes, both accelerometer conventions and both
frames, and the edge cases: level at the four cardinal headings, the wrap at
0/360, +-90 deg bank, body x within 0.1 deg of vertical, zero accelerometer
and zero calibrated field (both NaN).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..apply import apply_calibration
from ..calfile import Calibration
from ..conventions import AccelConvention, Conventions, Frame, parse_axes
from ..heading import heading_deg, level_frame, roll_pitch_deg
from . import c_header

COLUMNS = ["name", "conv", "frame", "ax", "ay", "az", "mx", "my", "mz", "cx", "cy", "cz",
           "heading_deg", "roll_deg", "pitch_deg"]
#: The C library reports no heading when body x is this close to vertical
#: (horizontal part of the unit x axis); the expected heading is NaN there.
MIN_HORIZONTAL = 1e-4
HEADER_NAME = "ecompass_calibration.h"
CSV_NAME = "vectors.csv"
#: Earth field for the synthetic rows: 0.5 G, 60 deg inclination, in NED.
FIELD_NED = 0.5 * np.array([np.cos(np.radians(60.0)), 0.0, np.sin(np.radians(60.0))])


def test_calibration() -> Calibration:
    """A calibration that exercises every part of the C path.

    The matrix is not symmetric (a 2 deg alignment rotation times a soft-iron
    matrix) so all nine elements matter, and both axis maps are non-trivial.
    """
    soft = np.array([[1.05, 0.02, -0.01], [0.02, 0.97, 0.03], [-0.01, 0.03, 1.01]])
    align = Rotation.from_euler("zyx", [2.0, -1.0, 0.5], degrees=True).as_matrix()
    conv = Conventions(accel_convention=AccelConvention.SPECIFIC_FORCE.value, mag_units="gauss",
                       accel_units="g", accel_axes="x,-y,-z", mag_axes="y,x,-z", frame=Frame.Z_DOWN.value)
    return Calibration(offset=np.array([0.12, -0.05, 0.3]), matrix=align @ soft, model="full",
                       conventions=conv, field_strength=0.5, residual_pct=0.0, samples=0,
                       created="2026-01-01T00:00:00Z", tool="ecompass test vectors")


def _rows_truth():
    """(name, conv, frame, body-to-NED rotation or None, scale of accel, special) per row."""
    rows = []
    for yaw in (0.0, 90.0, 180.0, 270.0):
        rows.append((f"level_{yaw:g}", "specific-force", "z-down", ("ZYX", [yaw, 0, 0]), 1.0, None))
    rows.append(("wrap_359.995", "specific-force", "z-down", ("ZYX", [359.995, 0.3, -0.2]), 1.0, None))
    rows.append(("wrap_0.005", "gravity", "z-down", ("ZYX", [0.005, -0.2, 0.1]), 1.0, None))
    rows.append(("bank_+90", "specific-force", "z-down", ("ZYX", [33.0, 0, 90.0]), 1.0, None))
    rows.append(("bank_-90", "specific-force", "z-up", ("ZYX", [-120.0, 0, -90.0]), 1.0, None))
    rows.append(("pitch_+89.9", "specific-force", "z-down", ("ZYX", [45.0, 89.9, 10.0]), 1.0, None))
    rows.append(("pitch_-89.9", "gravity", "z-down", ("ZYX", [200.0, -89.9, -30.0]), 1.0, None))
    rows.append(("upside_down", "specific-force", "z-down", ("ZYX", [75.0, 10.0, 179.0]), 1.0, None))
    rows.append(("m_per_s2", "specific-force", "z-up", ("ZYX", [300.0, -20.0, 40.0]), 9.80665, None))
    rows.append(("zero_accel", "specific-force", "z-down", ("ZYX", [10.0, 0, 0]), 1.0, "zero_accel"))
    rows.append(("zero_field", "gravity", "z-down", ("ZYX", [10.0, 5.0, 0]), 1.0, "zero_field"))
    rng = np.random.default_rng(20260101)
    for i in range(24):
        conv = ("gravity", "specific-force")[i % 2]
        frame = ("z-down", "z-up")[(i // 2) % 2]
        q = Rotation.random(random_state=rng).as_quat()
        rows.append((f"random_{i:02d}", conv, frame, ("quat", q), (1.0, 9.80665)[(i // 4) % 2], None))
    return rows


def _rotation(spec) -> Rotation:
    kind, v = spec
    return Rotation.from_quat(v) if kind == "quat" else Rotation.from_euler("ZYX", v, degrees=True)


def vectors(cal: Calibration | None = None) -> list:
    """The test rows as lists of values in :data:`COLUMNS` order.

    Inputs are what the sensor reports (before the calibration's axis maps);
    expected values are ecompass's, computed in float64 from the inputs as
    written (so the C side sees the same decimal numbers).
    """
    cal = cal or test_calibration()
    pm = parse_axes(cal.conventions.mag_axes)
    pa = parse_axes(cal.conventions.accel_axes)
    minv = np.linalg.inv(cal.matrix)
    out = []
    for name, conv, frame, spec, scale, special in _rows_truth():
        rot = _rotation(spec)
        down_frd = rot.inv().apply([0.0, 0.0, 1.0])
        field_frd = rot.inv().apply(FIELD_NED)
        flip = np.diag([1.0, -1.0, -1.0]) if frame == "z-up" else np.eye(3)  # FRD -> FLU body
        down, m_true = flip @ down_frd, flip @ field_frd
        accel_body = scale * (down if conv == "gravity" else -down)
        raw_body = minv @ m_true + cal.offset
        if special == "zero_accel":
            accel_body = np.zeros(3)
        if special == "zero_field":
            raw_body = np.array(cal.offset, float)
        accel_file = pa.T @ accel_body
        mag_file = pm.T @ raw_body
        # Write, read back, compute: both sides start from the same decimals.
        accel_file = np.array([float(repr(float(x))) for x in accel_file])
        mag_file = np.array([float(repr(float(x))) for x in mag_file])
        acc = pa @ accel_file
        d = acc if conv == "gravity" else -acc
        m = apply_calibration(pm @ mag_file, cal.offset, cal.matrix)
        h = float(heading_deg(d, m))
        n, e, _ = level_frame(d[None, :], m[None, :])
        if np.hypot(e[0, 0], n[0, 0]) < MIN_HORIZONTAL:
            h = float("nan")
        roll, pitch = roll_pitch_deg(d[None, :], frame)
        out.append([name, conv, frame, *accel_file, *mag_file, *m, h, float(roll[0]), float(pitch[0])])
    return out


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    v = float(v)
    return "nan" if not np.isfinite(v) else repr(v)


def csv_text(rows: list) -> str:
    """Rows as CSV (floats written exactly, NaN as ``nan``)."""
    lines = ["# ecompass shared test vectors: written by python -m ecompass.export.vectors; do not edit",
             ",".join(COLUMNS)]
    lines += [",".join(_fmt(v) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def header_text(cal: Calibration | None = None) -> str:
    """The test calibration as the c-header export."""
    return c_header.to_text(cal or test_calibration()).text


def files() -> dict:
    """File name -> text, for :func:`write` and :func:`check`."""
    cal = test_calibration()
    return {CSV_NAME: csv_text(vectors(cal)), HEADER_NAME: header_text(cal)}


def write(folder: str) -> list:
    """Write the files into ``folder``; returns their paths."""
    out = []
    for name, text in files().items():
        p = Path(folder) / name
        p.write_text(text, encoding="utf-8")
        out.append(str(p))
    return out


def check(folder: str) -> list:
    """Names of the files in ``folder`` that differ from what :func:`write` would write."""
    bad = []
    for name, text in files().items():
        p = Path(folder) / name
        if not p.exists() or p.read_text(encoding="utf-8") != text:
            bad.append(name)
    return bad


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ecompass.export.vectors", description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="c/tests", help="folder (default c/tests)")
    ap.add_argument("--check", action="store_true", help="only compare with the files in --out")
    args = ap.parse_args(argv)
    if args.check:
        bad = check(args.out)
        if bad:
            print(f"{args.out}: out of date: {', '.join(bad)}; run python -m ecompass.export.vectors --out {args.out}",
                  file=sys.stderr)
            return 1
        print(f"{args.out}: vectors up to date")
        return 0
    for p in write(args.out):
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
