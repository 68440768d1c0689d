"""A header for the ecompass C library (``c/include/ecompass.h``).

It defines ``static const ecompass_calibration ECOMPASS_CALIBRATION`` with
``offset`` and row-major ``matrix`` so that ``m = M (raw - offset)``, plus
the conventions the firmware needs to get the same heading as ecompass:
the axis maps from the sensor's registers to body axes, the accelerometer
sign and the body frame. Units are those of the calibrated file unless
``--units`` says otherwise.
"""
from __future__ import annotations

import re

import numpy as np

from ..calfile import Calibration
from ..conventions import AccelConvention, Frame, parse_axes
from ..errors import UserError
from .common import Export, c_float, check_axes, check_units, floats_in, gauss_per_unit, header_lines, in_target_frame

NAME = "c-header"
SUMMARY = "C99 header for the ecompass C library: static const ecompass_calibration ECOMPASS_CALIBRATION"
EQUATION = "m = M (raw - offset), M row-major (ecompass_apply)"
UNITS = None
DEFAULT_AXES = "body"
GUARD = "ECOMPASS_CALIBRATION_H"


def axis_codes(spec: str) -> list:
    """An axis map ``"y,x,-z"`` as the C library's codes ``{2, 1, -3}`` (body[i] = sign * raw[|code| - 1])."""
    p = parse_axes(spec)
    out = []
    for row in p:
        j = int(np.argmax(np.abs(row)))
        out.append(int(np.sign(row[j])) * (j + 1))
    return out


def numbers(cal: Calibration, units=None, axes=None, **_):
    """``offset`` and ``matrix`` (see :func:`ecompass.export.px4.numbers`)."""
    units = check_units(NAME, units, None, cal.conventions.mag_units)
    axes = check_axes(axes, DEFAULT_AXES)
    b, m, p = in_target_frame(cal, units, axes)
    c = cal.conventions
    nums = {"offset": b, "matrix": m, "mag_axes": axis_codes(c.mag_axes), "accel_axes": axis_codes(c.accel_axes),
            "accel_convention": c.accel_convention, "frame": c.frame,
            "field_strength": float(cal.field_strength) / gauss_per_unit(units)}
    return nums, units, axes, p, [], []


def to_text(cal: Calibration, units=None, axes=None, **_) -> Export:
    """The header text."""
    nums, units, axes, p, warnings, notes = numbers(cal, units, axes)
    conv = ("ECOMPASS_GRAVITY" if nums["accel_convention"] == AccelConvention.GRAVITY.value
            else "ECOMPASS_SPECIFIC_FORCE")
    frame = "ECOMPASS_Z_DOWN" if nums["frame"] == Frame.Z_DOWN.value else "ECOMPASS_Z_UP"
    fs = c_float(nums["field_strength"]) if np.isfinite(nums["field_strength"]) else "0.0f"
    if axes == "body":
        usage = [" *   ecompass_remap(ECOMPASS_MAG_AXES, raw_mag, mag);      raw registers -> body axes",
                 " *   ecompass_apply(&ECOMPASS_CALIBRATION, mag, m);        m = M (mag - offset)"]
    else:
        usage = [" *   ecompass_apply(&ECOMPASS_CALIBRATION, raw_mag, cal);  sensor axes: calibrate first",
                 " *   ecompass_remap(ECOMPASS_MAG_AXES, cal, m);            then map to body axes"]
    lines = ["/*"] + [" *" + s[1:] for s in header_lines(cal, "*", "the ecompass C library", EQUATION, units, axes)]
    lines += [" *", " * Use (raw_mag in " + units + ", raw_acc in any units, both as the sensor reports them):"]
    lines += usage
    lines += [" *   ecompass_remap(ECOMPASS_ACCEL_AXES, raw_acc, acc);",
              " *   heading = ecompass_heading_deg(acc, m, ECOMPASS_CAL_ACCEL_CONVENTION);",
              " *   ecompass_roll_pitch_deg(acc, ECOMPASS_CAL_ACCEL_CONVENTION, ECOMPASS_CAL_FRAME, &roll, &pitch);",
              " */",
              f"#ifndef {GUARD}", f"#define {GUARD}", "", '#include "ecompass.h"', "",
              f'#define ECOMPASS_CAL_MAG_UNITS "{units}"',
              f"#define ECOMPASS_CAL_ACCEL_CONVENTION {conv}",
              f"#define ECOMPASS_CAL_FRAME {frame}",
              f"#define ECOMPASS_CAL_FIELD_STRENGTH {fs}  /* |m| after calibration, {units} */", "",
              "/* body[i] = sign * raw[|code| - 1] (from mag_axes " + cal.conventions.mag_axes
              + " and accel_axes " + cal.conventions.accel_axes + ") */",
              "static const signed char ECOMPASS_MAG_AXES[3] = {" + ", ".join(map(str, nums["mag_axes"])) + "};",
              "static const signed char ECOMPASS_ACCEL_AXES[3] = {"
              + ", ".join(map(str, nums["accel_axes"])) + "};", "",
              "static const ecompass_calibration ECOMPASS_CALIBRATION = {",
              "    {" + ", ".join(c_float(x) for x in nums["offset"]) + "},",
              "    {" + ",\n     ".join(", ".join(c_float(x) for x in row) for row in nums["matrix"]) + "}",
              "};", "", f"#endif /* {GUARD} */"]
    return Export(NAME, "\n".join(lines) + "\n", nums, units, axes, p, warnings, notes)


def parse(text: str) -> dict:
    """``offset`` and ``matrix`` back from the header."""
    mt = re.search(r"ecompass_calibration\s+ECOMPASS_CALIBRATION\s*=\s*\{(.*?)\}\s*;", text, re.S)
    if not mt:
        raise UserError(f"{NAME}: no 'ecompass_calibration ECOMPASS_CALIBRATION = {{...}};' found")
    vals = floats_in(mt.group(1))
    if len(vals) != 12:
        raise UserError(f"{NAME}: ECOMPASS_CALIBRATION needs 12 numbers (3 offsets, 9 matrix), found {len(vals)}")
    return {"offset": np.array(vals[:3]), "matrix": np.array(vals[3:]).reshape(3, 3)}


def from_numbers(nums: dict):
    """``(offset, matrix)`` with ``m = matrix (raw - offset)``."""
    return np.asarray(nums["offset"], float), np.asarray(nums["matrix"], float)


def apply_target(nums: dict, raw: np.ndarray) -> np.ndarray:
    """``ecompass_apply``: ``M (raw - offset)``."""
    return (np.asarray(raw, float) - np.asarray(nums["offset"], float)) @ np.asarray(nums["matrix"], float).T
