"""x-io Fusion: the soft-iron matrix and hard-iron offset of ``FusionModelMagnetic``.

Current Fusion applies ``FusionModelMagnetic(uncalibrated, softIronMatrix,
hardIronOffset) = softIronMatrix (uncalibrated - hardIronOffset)`` with a
full, row-major ``FusionMatrix``; the Python package ``imufusion`` has the
same model as ``imufusion.model_magnetic``. Releases before the rename call
it ``FusionCalibrationMagnetic`` (same equation). The oldest releases (the
``FusionVector3`` API) subtracted the offset *after* the matrix,
``S m - h``; for those the offset to use is ``S h`` (given in a comment).

Fusion works in any units; the default is the units of the calibrated file.
"""
from __future__ import annotations

import re

import numpy as np

from ..calfile import Calibration
from ..errors import UserError
from .common import (Export, axes_note, c_float, check_axes, check_units, floats_in, header_lines,
                     in_target_frame, num)

NAME = "fusion"
SUMMARY = "x-io Fusion FusionModelMagnetic softIronMatrix / hardIronOffset, as C (--lang c) or Python (--lang python)"
EQUATION = "m = softIronMatrix (uncalibrated - hardIronOffset)"
UNITS = None
DEFAULT_AXES = "sensor"
LANGS = ("c", "python")


def numbers(cal: Calibration, units=None, axes=None, **_):
    """``softIronMatrix`` and ``hardIronOffset`` (see :func:`ecompass.export.px4.numbers`)."""
    units = check_units(NAME, units, None, cal.conventions.mag_units)
    axes = check_axes(axes, DEFAULT_AXES)
    h, s, p = in_target_frame(cal, units, axes)
    notes = axes_note(cal, NAME, axes, "Fusion's examples apply the calibration before FusionRemap")
    return {"softIronMatrix": s, "hardIronOffset": h}, units, axes, p, [], notes


def to_text(cal: Calibration, units=None, axes=None, lang: str | None = None, **_) -> Export:
    """A C (``lang="c"``, default) or Python (``lang="python"``) snippet."""
    lang = lang or "c"
    if lang not in LANGS:
        raise UserError(f"--lang {lang!r}: use c or python")
    nums, units, axes, p, warnings, notes = numbers(cal, units, axes)
    s, h = nums["softIronMatrix"], nums["hardIronOffset"]
    legacy = s @ h
    if lang == "c":
        lines = ["/*"] + [" *" + x[1:] for x in header_lines(cal, "*", "x-io Fusion (C)", EQUATION, units, axes)]
        lines += [" * Use: magnetometer = FusionModelMagnetic(magnetometer, softIronMatrix, hardIronOffset);",
                  " * Oldest Fusion (FusionVector3 API, S m - h): use hardIronBias = {"
                  + ", ".join(c_float(x) for x in legacy) + "}.", " */",
                  "const FusionMatrix softIronMatrix = {" + ", ".join(c_float(x) for x in s.ravel()) + "};",
                  "const FusionVector hardIronOffset = {" + ", ".join(c_float(x) for x in h) + "};"]
    else:
        lines = header_lines(cal, "#", "x-io Fusion (Python imufusion)", EQUATION, units, axes)
        lines += ["# Use: magnetometer = imufusion.model_magnetic(magnetometer, soft_iron_matrix, hard_iron_offset)",
                  "# Oldest Fusion (S m - h): hard_iron_bias = numpy.array(["
                  + ", ".join(num(x) for x in legacy) + "])",
                  "import numpy", "",
                  "soft_iron_matrix = numpy.array([" + ", ".join(
                      "[" + ", ".join(num(x) for x in row) + "]" for row in s) + "])",
                  "hard_iron_offset = numpy.array([" + ", ".join(num(x) for x in h) + "])"]
    return Export(NAME, "\n".join(lines) + "\n", nums, units, axes, p, warnings, notes)


def parse(text: str) -> dict:
    """``softIronMatrix`` and ``hardIronOffset`` back from either snippet."""
    ms = re.search(r"(?:softIronMatrix|soft_iron_matrix)\s*=\s*(?:numpy\.array\()?(\{[^;]*?\}|\[.*?\]\))",
                   text, re.S)
    mh = re.search(r"(?:hardIronOffset|hard_iron_offset)\s*=\s*(?:numpy\.array\()?(\{[^;]*?\}|\[.*?\])", text, re.S)
    if not (ms and mh):
        raise UserError(f"{NAME}: expected softIronMatrix and hardIronOffset (or their Python names)")
    s, h = floats_in(ms.group(1)), floats_in(mh.group(1))
    if len(s) != 9 or len(h) != 3:
        raise UserError(f"{NAME}: the matrix needs 9 values and the offset 3, found {len(s)} and {len(h)}")
    return {"softIronMatrix": np.array(s).reshape(3, 3), "hardIronOffset": np.array(h)}


def from_numbers(nums: dict):
    """``(offset, matrix)`` with ``m = matrix (raw - offset)``."""
    return np.asarray(nums["hardIronOffset"], float), np.asarray(nums["softIronMatrix"], float)


def apply_target(nums: dict, raw: np.ndarray) -> np.ndarray:
    """``FusionModelMagnetic``: ``softIronMatrix (uncalibrated - hardIronOffset)``."""
    s = np.asarray(nums["softIronMatrix"], float)
    return (np.asarray(raw, float) - np.asarray(nums["hardIronOffset"], float)) @ s.T
