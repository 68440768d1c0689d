"""ArduPilot: ``COMPASS_*`` parameters in a ``.param`` file.

ArduPilot (``AP_Compass_Backend::correct_field``) first rotates the raw
field into the vehicle frame (``COMPASS_ORIENT`` / ``AHRS_ORIENTATION``),
then corrects it in milligauss as::

    mag = mag + ofs                  # COMPASS_OFS_*: the offsets are ADDED
    mag = scale * mag                # COMPASS_SCALE, only if 0.85..1.4 (COMPASS_MIN/MAX_SCALE_FACTOR)
    mag = D mag                      # D = [[DIA_X, ODI_X, ODI_Y], [ODI_X, DIA_Y, ODI_Z], [ODI_Y, ODI_Z, DIA_Z]]

So ``COMPASS_OFS = -b`` and the calibration lives in body axes. ecompass
puts the whole symmetric matrix in ``DIA``/``ODI`` and writes
``COMPASS_SCALE = 1`` so that a scale left over from an earlier calibration
cannot multiply the new one.
"""
from __future__ import annotations

import re

import numpy as np

from ..calfile import Calibration
from ..errors import UserError
from . import motor
from .common import Export, axes_note, check_axes, check_units, header_lines, in_target_frame, num, symmetric_matrix

NAME = "ardupilot-params"
SUMMARY = "ArduPilot COMPASS_OFS/DIA/ODI/SCALE (milligauss, D scale (raw + ofs)) as a .param file"
EQUATION = ("m = D * SCALE * (raw + [OFS_X, OFS_Y, OFS_Z]), "
            "D = [[DIA_X, ODI_X, ODI_Y], [ODI_X, DIA_Y, ODI_Z], [ODI_Y, ODI_Z, DIA_Z]]")
UNITS = "mgauss"
DEFAULT_AXES = "body"
INSTANCES = range(3)
#: ArduPilot applies COMPASS_SCALE only inside these limits (COMPASS_MIN/MAX_SCALE_FACTOR).
SCALE_LIMITS = (0.85, 1.4)
#: ArduPilot's pre-arm check refuses offsets longer than COMPASS_OFFS_MAX (default, mG).
OFFS_MAX_DEFAULT = 1800.0
#: The calibrator's acceptance limits on DIA and |ODI|.
DIA_LIMITS = (0.2, 5.0)
ODI_LIMIT = 1.0


def names(instance: int = 0) -> dict:
    """Parameter names of compass ``instance`` (0 -> COMPASS_OFS_X, 1 -> COMPASS_OFS2_X ...)."""
    n = "" if instance == 0 else str(instance + 1)
    return {"ofs": [f"COMPASS_OFS{n}_{a}" for a in "XYZ"], "dia": [f"COMPASS_DIA{n}_{a}" for a in "XYZ"],
            "odi": [f"COMPASS_ODI{n}_{a}" for a in "XYZ"], "scale": f"COMPASS_SCALE{n}"}


def numbers(cal: Calibration, units=None, axes=None, instance: int = 0):
    """ArduPilot parameter values for ``cal`` (see :func:`ecompass.export.px4.numbers`)."""
    if instance not in INSTANCES:
        raise UserError(f"--instance {instance}: ArduPilot has compasses 0..{INSTANCES[-1]} "
                        "(COMPASS_OFS, COMPASS_OFS2, COMPASS_OFS3)")
    units = check_units(NAME, units, UNITS, UNITS)
    axes = check_axes(axes, DEFAULT_AXES)
    b, m, p = in_target_frame(cal, units, axes)
    d, warnings = symmetric_matrix(NAME, m, "COMPASS_ODI_* fill both triangles of the matrix")
    nm = names(instance)
    nums = {}
    for k, v in zip(nm["ofs"], -b):          # ArduPilot adds its offsets
        nums[k] = float(v)
    for k, v in zip(nm["dia"], np.diag(d)):
        nums[k] = float(v)
    for k, v in zip(nm["odi"], (d[0, 1], d[0, 2], d[1, 2])):
        nums[k] = float(v)
    nums[nm["scale"]] = 1.0
    nums.update(motor.ardupilot_numbers(cal, d, instance, p))
    notes = axes_note(cal, NAME, axes, "ArduPilot applies COMPASS_OFS/DIA/ODI after COMPASS_ORIENT")
    dia = np.diag(d)
    odi = np.array([d[0, 1], d[0, 2], d[1, 2]])
    if np.any(dia < DIA_LIMITS[0]) or np.any(dia > DIA_LIMITS[1]) or np.any(np.abs(odi) >= ODI_LIMIT):
        warnings.append(f"{NAME}: DIA {np.round(dia, 4).tolist()} / ODI {np.round(odi, 4).tolist()} are outside "
                        f"the limits ArduPilot's own calibrator accepts (DIA {DIA_LIMITS[0]}..{DIA_LIMITS[1]}, "
                        f"|ODI| < {ODI_LIMIT}); ArduPilot applies them as given, but check the calibration")
    length = float(np.linalg.norm(b))
    if length > OFFS_MAX_DEFAULT:
        notes.append(f"{NAME}: the offsets are {length:.0f} mG long; ArduPilot's pre-arm check refuses more than "
                     f"COMPASS_OFFS_MAX (default {OFFS_MAX_DEFAULT:.0f} mG)")
    if np.isfinite(cal.field_strength):
        mg = cal.field_strength * 1000.0
        if not 150.0 <= mg <= 950.0:
            notes.append(f"{NAME}: the corrected field is {mg:.0f} mG, outside ArduPilot's 150..950 mG radius "
                         "limits; calibrate with --location (or --field) so the field has its physical size")
    return nums, units, axes, p, warnings, notes


def to_text(cal: Calibration, units=None, axes=None, instance: int = 0, **_) -> Export:
    """The ``.param`` file (``NAME,VALUE`` a line, ``#`` comments)."""
    nums, units, axes, p, warnings, notes = numbers(cal, units, axes, instance)
    lines = header_lines(cal, "#", "ArduPilot", EQUATION, units, axes)
    lines += ["# COMPASS_OFS_* are ADDED to the raw field (they are minus the hard-iron offset).",
              "# COMPASS_SCALE is 1: the matrix already carries the whole scale."]
    if "COMPASS_MOTCT" in nums:
        lines += ["# COMPASS_MOT* are ADDED to the corrected field times the current (A) or throttle (0..1) "
                  "selected by COMPASS_MOTCT (1 throttle, 2 current), in mG per unit."]
        if "COMPASS_PMOT_EN" in nums:
            lines += ["# COMPASS_PMOT_EN 0: the per-motor compensation would replace COMPASS_MOT on this compass; "
                      "ecompass does not fit COMPASS_PMOT1..4 (one current or throttle, not each motor's output)."]
    lines += [f"{k},{int(v)}" if k in ("COMPASS_MOTCT", "COMPASS_PMOT_EN") else f"{k},{num(v)}"
              for k, v in nums.items()]
    return Export(NAME, "\n".join(lines) + "\n", nums, units, axes, p, warnings, notes)


def parse(text: str) -> dict:
    """Read ``COMPASS_OFS/DIA/ODI/SCALE`` values back (``NAME,VALUE`` or ``NAME VALUE`` lines)."""
    out = {}
    for line in text.splitlines():
        s = line.split("#", 1)[0].strip()
        if not s:
            continue
        f = re.split(r"[\t ,]+", s)
        if len(f) >= 2 and re.fullmatch(r"COMPASS_(OFS|DIA|ODI|MOT)\d?_[XYZ]|COMPASS_SCALE\d?|COMPASS_MOTCT|"
                                        r"COMPASS_PMOT(_EN|_EXP|[1-4]_[XYZ])", f[0]):
            try:
                out[f[0]] = float(f[1])
            except ValueError:
                raise UserError(f"{NAME}: {f[0]} = {f[1]!r} is not a number") from None
    return out


def _instance(nums: dict) -> int:
    found = set()
    for k in nums:
        mt = re.fullmatch(r"COMPASS_(?:OFS|DIA|ODI|SCALE|MOT)(\d?)(?:_[XYZ])?", k)
        if mt:
            found.add(int(mt.group(1) or 1) - 1)
    if len(found) != 1:
        raise UserError(f"{NAME}: expected the parameters of one compass, found compasses {sorted(found)}")
    return found.pop()


def _parts(nums: dict):
    nm = names(_instance(nums))
    ofs = np.array([nums[k] for k in nm["ofs"]])
    dx, dy, dz = (nums.get(k, 0.0) for k in nm["dia"])
    ox, oy, oz = (nums.get(k, 0.0) for k in nm["odi"])
    if dx == 0.0 and dy == 0.0 and dz == 0.0:
        dx = dy = dz = 1.0                      # ArduPilot treats all-zero diagonals as unset
    d = np.array([[dx, ox, oy], [ox, dy, oz], [oy, oz, dz]])
    scale = nums.get(nm["scale"], 0.0)
    if not SCALE_LIMITS[0] <= scale <= SCALE_LIMITS[1]:
        scale = 1.0                             # outside the limits ArduPilot ignores it
    return ofs, d, scale


def from_numbers(nums: dict):
    """ArduPilot values as ``(offset, matrix)`` with ``m = matrix (raw - offset)`` (mG, body axes)."""
    ofs, d, scale = _parts(nums)
    return -ofs, scale * d


def motor_from_numbers(nums: dict):
    """``(kind, k)`` of the motor compensation: ``k`` in Gauss per unit of the raw field, or None.

    Inverts ``COMPASS_MOT = -D k`` (milligauss per unit, see :mod:`ecompass.export.motor`).
    """
    kind = motor.kind_from_code(nums.get("COMPASS_MOTCT", 0.0), motor.ARDUPILOT_MOTCT, "COMPASS_MOTCT")
    if _per_motor(nums):
        raise UserError(f"{NAME}: COMPASS_PMOT_EN is 1: ArduPilot corrects the first compass with its per-motor "
                        "compensation (COMPASS_PMOT1..4_X/Y/Z times (motor output x battery voltage) to the power "
                        "COMPASS_PMOT_EXP) instead of COMPASS_MOT; ecompass fits one current or throttle, not "
                        "each motor's output, and cannot read it")
    if kind is None:
        return None
    _, d, scale = _parts(nums)
    names = motor.ardupilot_names(_instance(nums))
    mot = np.array([nums.get(k, 0.0) for k in names])
    return kind, -np.linalg.solve(d, mot) / 1000.0


def _per_motor(nums: dict) -> bool:
    """Whether ArduPilot's per-motor compensation replaces COMPASS_MOT (enabled, first compass)."""
    return int(round(nums.get("COMPASS_PMOT_EN", 0.0))) != 0 and _instance(nums) == 0


def apply_target(nums: dict, raw: np.ndarray, u=None) -> np.ndarray:
    """ArduPilot's own correction ``D (scale (raw + ofs)) + COMPASS_MOT u``.

    With ``COMPASS_PMOT_EN`` 1 the first compass gets the per-motor term instead
    of ``COMPASS_MOT u``, as ArduPilot does; that term needs each motor's output,
    which this function does not take: it is left out when all ``COMPASS_PMOT*``
    coefficients are zero and refused (ValueError) otherwise.

    Parameters
    ----------
    nums : dict
        ``COMPASS_*`` values.
    raw : numpy.ndarray, shape (N, 3) or (3,)
        Raw field after ArduPilot's rotation, milligauss.
    u : numpy.ndarray, shape (N,), optional
        Battery current (A) or throttle (0..1), as ``COMPASS_MOTCT`` selects;
        the motor term is left out when ``None`` or ``COMPASS_MOTCT`` is 0.
    """
    ofs, d, scale = _parts(nums)
    mag = np.asarray(raw, float) + ofs
    mag = scale * mag
    out = mag @ d.T
    if _per_motor(nums):
        if any(v != 0.0 for k, v in nums.items() if re.fullmatch(r"COMPASS_PMOT[1-4]_[XYZ]", k)):
            raise ValueError("COMPASS_PMOT1..4 need each motor's output")
    elif u is not None and int(round(nums.get("COMPASS_MOTCT", 0.0))) != 0:
        names = motor.ardupilot_names(_instance(nums))
        mot = np.array([nums.get(k, 0.0) for k in names])
        out = out + np.multiply.outer(np.asarray(u, float), mot)
    return out
