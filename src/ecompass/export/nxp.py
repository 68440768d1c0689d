"""NXP sensor fusion: ``V``, ``invW`` and ``B`` of ``struct MagCalibration``.

NXP's ``fInvertMagCal`` computes ``fBc = finvW (fBp - fV)`` in uT, with the
full 3x3 ``finvW``; ``fB`` is the geomagnetic field strength in uT. ``fBp``
is the field after the sensor driver has mapped the chip's axes into the
library's frame (NED, Android or Windows 8), so the default here is
ecompass's body axes; ``--axes sensor`` gives the chip's own axes. That
mapping, and the uT units, are why values taken from MotionCal (raw
serial-line axes) do not work unchanged in NXP's library.
"""
from __future__ import annotations

import re

import numpy as np

from ..calfile import Calibration
from ..errors import UserError
from .common import (NUMBER_RE, Export, axes_note, c_float, check_axes, check_units, floats_in, header_lines,
                     field_ut, in_target_frame)

NAME = "nxp"
SUMMARY = "NXP sensor fusion V, invW, B (uT, invW (Bp - V)) as C initialisers"
EQUATION = "Bc = invW (Bp - V), uT"
UNITS = "ut"
DEFAULT_AXES = "body"


def numbers(cal: Calibration, units=None, axes=None, **_):
    """``V``, ``invW`` and ``B`` for ``cal`` (see :func:`ecompass.export.px4.numbers`)."""
    units = check_units(NAME, units, UNITS, UNITS)
    axes = check_axes(axes, DEFAULT_AXES)
    v, m, p = in_target_frame(cal, units, axes)
    warnings = []
    b = field_ut(cal, NAME, warnings)
    notes = [f"{NAME}: NXP's library keeps calibrating in the background and can replace these values "
             "with its own; load them after its initialisation"]
    notes += axes_note(cal, NAME, axes, "NXP applies V and invW after its driver maps the chip axes")
    return {"V": v, "invW": m, "B": float(b)}, units, axes, p, warnings, notes


def to_text(cal: Calibration, units=None, axes=None, **_) -> Export:
    """C initialisers for ``fV``, ``finvW`` and ``fB``."""
    nums, units, axes, p, warnings, notes = numbers(cal, units, axes)
    lines = ["/*"] + [" *" + s[1:] for s in header_lines(cal, "*", "NXP sensor fusion", EQUATION, units, axes)]
    lines += [" * Copy into struct MagCalibration: fV, finvW and fB.", " */"]
    w = nums["invW"]
    lines += [
        "const float V[3] = {" + ", ".join(c_float(x) for x in nums["V"]) + "};  /* fV, hard iron, uT */",
        "const float invW[3][3] = {" + ", ".join("{" + ", ".join(c_float(x) for x in row) + "}" for row in w)
        + "};  /* finvW, inverse soft iron */",
        f"const float B = {c_float(nums['B'])};  /* fB, field strength, uT */",
    ]
    return Export(NAME, "\n".join(lines) + "\n", nums, units, axes, p, warnings, notes)


def parse(text: str) -> dict:
    """``V``, ``invW`` and ``B`` back from the C initialisers."""
    mv = re.search(r"V\[3\]\s*=\s*\{([^}]*)\}", text)
    mw = re.search(r"invW\[3\]\[3\]\s*=\s*\{(.*?)\}\s*;", text, re.S)
    mb = re.search(r"\bB\s*=\s*(" + NUMBER_RE + ")", text)
    if not (mv and mw and mb):
        raise UserError(f"{NAME}: expected V[3], invW[3][3] and B initialisers")
    v, w = floats_in(mv.group(1)), floats_in(mw.group(1))
    if len(v) != 3 or len(w) != 9:
        raise UserError(f"{NAME}: V needs 3 values and invW 9, found {len(v)} and {len(w)}")
    return {"V": np.array(v), "invW": np.array(w).reshape(3, 3), "B": float(mb.group(1))}


def from_numbers(nums: dict):
    """``(offset, matrix)`` with ``m = matrix (raw - offset)`` (uT, NXP's axes)."""
    return np.asarray(nums["V"], float), np.asarray(nums["invW"], float)


def apply_target(nums: dict, raw: np.ndarray) -> np.ndarray:
    """NXP's ``fInvertMagCal``: ``invW (Bp - V)``, uT."""
    return (np.asarray(raw, float) - np.asarray(nums["V"], float)) @ np.asarray(nums["invW"], float).T
