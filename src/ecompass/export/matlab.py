"""MATLAB: ``A`` and ``b`` for ``C = (D - b) * A``, the convention of ``magcal``.

MATLAB's ``magcal`` returns ``[A, b, expmfs]`` for row-vector data ``D``
(N-by-3) and corrects with ``C = (D - b) * A``. With ecompass's column form
``m = M (raw - b)`` that is ``A = M'`` (the transpose) and the same ``b``.
``A`` may be any 3x3 matrix, so nothing is lost. MATLAB works in the units
of ``D``; the default is the units of the calibrated file.
"""
from __future__ import annotations

import re

import numpy as np

from ..calfile import Calibration
from ..errors import UserError
from .common import (Export, axes_note, check_axes, check_units, floats_in, gauss_per_unit, header_lines,
                     in_target_frame, num)

NAME = "matlab"
SUMMARY = "MATLAB A and b for C = (D - b) * A (row vectors, magcal's convention)"
EQUATION = "C = (D - b) * A, D is N-by-3 (one sample a row)"
UNITS = None
DEFAULT_AXES = "sensor"


def numbers(cal: Calibration, units=None, axes=None, **_):
    """``A``, ``b`` and ``expmfs`` (see :func:`ecompass.export.px4.numbers`)."""
    units = check_units(NAME, units, None, cal.conventions.mag_units)
    axes = check_axes(axes, DEFAULT_AXES)
    b, m, p = in_target_frame(cal, units, axes)
    notes = axes_note(cal, NAME, axes, "D is usually the raw data as recorded")
    fs = float(cal.field_strength) / gauss_per_unit(units)
    return {"A": m.T.copy(), "b": b, "expmfs": fs}, units, axes, p, [], notes


def to_text(cal: Calibration, units=None, axes=None, **_) -> Export:
    """A MATLAB script defining ``A``, ``b`` and ``expmfs``."""
    nums, units, axes, p, warnings, notes = numbers(cal, units, axes)
    a = nums["A"]
    lines = header_lines(cal, "%", "MATLAB", EQUATION, units, axes)
    lines += ["A = [" + "; ".join(" ".join(num(x) for x in row) for row in a) + "];",
              "b = [" + " ".join(num(x) for x in nums["b"]) + "];",
              f"expmfs = {num(nums['expmfs'])};  % field strength after correction, {units}",
              "% C = (D - b) * A;"]
    return Export(NAME, "\n".join(lines) + "\n", nums, units, axes, p, warnings, notes)


def parse(text: str) -> dict:
    """``A`` and ``b`` back from the script."""
    ma = re.search(r"^A\s*=\s*\[([^\]]*)\]", text, re.M)
    mb = re.search(r"^b\s*=\s*\[([^\]]*)\]", text, re.M)
    if not (ma and mb):
        raise UserError(f"{NAME}: expected lines 'A = [...]' and 'b = [...]'")
    a, b = floats_in(ma.group(1)), floats_in(mb.group(1))
    if len(a) != 9 or len(b) != 3:
        raise UserError(f"{NAME}: A needs 9 values and b 3, found {len(a)} and {len(b)}")
    return {"A": np.array(a).reshape(3, 3), "b": np.array(b)}


def from_numbers(nums: dict):
    """``(offset, matrix)`` with ``m = matrix (raw - offset)``: ``matrix = A'``."""
    return np.asarray(nums["b"], float), np.asarray(nums["A"], float).T


def apply_target(nums: dict, raw: np.ndarray) -> np.ndarray:
    """MATLAB's ``(D - b) * A`` for row-vector data."""
    return (np.asarray(raw, float) - np.asarray(nums["b"], float)) @ np.asarray(nums["A"], float)
