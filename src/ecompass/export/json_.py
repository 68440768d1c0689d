"""The calibration file itself (``ecompass-calibration`` JSON)."""
from __future__ import annotations

import json

import numpy as np

from .. import calfile
from ..calfile import Calibration
from ..errors import UserError
from .common import Export

NAME = "json"
SUMMARY = "the ecompass calibration file itself (JSON, m = M (raw - b), Gauss, body axes)"
EQUATION = calfile.APPLY
UNITS = "gauss"
DEFAULT_AXES = "body"


def to_text(cal: Calibration, units=None, axes=None, **_) -> Export:
    """The JSON text (``units`` and ``axes`` must be the file's own)."""
    if units not in (None, "gauss") or axes not in (None, "body"):
        raise UserError("--to json writes the calibration file as it is (Gauss, body axes); drop --units/--axes")
    nums = {"offset": np.asarray(cal.offset, float), "matrix": np.asarray(cal.matrix, float)}
    return Export(NAME, calfile.dumps(cal), nums, "gauss", "body", np.eye(3))


def parse(text: str) -> dict:
    try:
        cal = calfile.from_dict(json.loads(text), "<json export>")
    except json.JSONDecodeError as e:
        raise UserError(f"json: not valid JSON ({e.msg})") from None
    return {"offset": cal.offset, "matrix": cal.matrix}


def from_numbers(nums: dict):
    return np.asarray(nums["offset"], float), np.asarray(nums["matrix"], float)


def apply_target(nums: dict, raw: np.ndarray) -> np.ndarray:
    """ecompass's own ``M (raw - b)``."""
    return (np.asarray(raw, float) - np.asarray(nums["offset"], float)) @ np.asarray(nums["matrix"], float).T
