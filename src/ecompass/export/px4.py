"""PX4: ``CAL_MAGn_*`` parameters in a QGroundControl parameter file.

PX4 corrects a magnetometer sample as ``R S (raw - ofs)`` (``calibration::
Magnetometer::Correct``): ``ofs`` is ``CAL_MAGn_XOFF/YOFF/ZOFF`` in Gauss,
``S`` is the symmetric matrix with ``CAL_MAGn_XSCALE/YSCALE/ZSCALE`` on the
diagonal and ``XODIAG = S01``, ``YODIAG = S02``, ``ZODIAG = S12`` off it, and
``R`` is the sensor rotation (``CAL_MAGn_ROT`` or the board rotation) applied
*after* the correction. The offsets and matrix therefore live in the
magnetometer's own axes, which is why ``sensor`` axes are the default here.
"""
from __future__ import annotations

import re

import numpy as np

from ..calfile import Calibration
from ..errors import UserError
from . import motor
from .common import Export, axes_note, check_axes, check_units, header_lines, in_target_frame, num, symmetric_matrix

NAME = "px4-params"
SUMMARY = "PX4 CAL_MAGn_* (Gauss, S (raw - ofs)) as a QGroundControl parameter file"
EQUATION = ("m = S (raw - [XOFF, YOFF, ZOFF]), "
            "S = [[XSCALE, XODIAG, YODIAG], [XODIAG, YSCALE, ZODIAG], [YODIAG, ZODIAG, ZSCALE]]")
UNITS = "gauss"
DEFAULT_AXES = "sensor"
INSTANCES = range(4)
MAV_PARAM_TYPE_REAL32 = 9
MAV_PARAM_TYPE_INT32 = 6
_COMP = ("XCOMP", "YCOMP", "ZCOMP")
_SUFFIXES = ("XOFF", "YOFF", "ZOFF", "XSCALE", "YSCALE", "ZSCALE", "XODIAG", "YODIAG", "ZODIAG")


def _prefix(instance: int) -> str:
    return f"CAL_MAG{instance}_"


def numbers(cal: Calibration, units=None, axes=None, instance: int = 0):
    """PX4 parameter values for ``cal``.

    Returns
    -------
    nums : dict
        Parameter name -> value (Gauss for the offsets).
    units, axes, p, warnings, notes
        As in :class:`~ecompass.export.common.Export`.
    """
    if instance not in INSTANCES:
        raise UserError(f"--instance {instance}: PX4 has calibration slots 0..{INSTANCES[-1]}")
    units = check_units(NAME, units, UNITS, UNITS)
    axes = check_axes(axes, DEFAULT_AXES)
    b, m, p = in_target_frame(cal, units, axes)
    s, warnings = symmetric_matrix(NAME, m, "CAL_MAGn_XODIAG/YODIAG/ZODIAG fill both triangles of S")
    pre = _prefix(instance)
    vals = [b[0], b[1], b[2], s[0, 0], s[1, 1], s[2, 2], s[0, 1], s[0, 2], s[1, 2]]
    nums = {pre + k: float(v) for k, v in zip(_SUFFIXES, vals)}
    nums.update(motor.px4_numbers(cal, axes, instance))
    if np.any(np.diag(s) <= 0):
        warnings.append(f"{NAME}: a scale (diagonal) is not positive; PX4 rejects non-positive "
                        "CAL_MAGn_*SCALE values and keeps its previous ones")
    notes = [f"{NAME}: PX4 applies slot {instance} to the magnetometer whose device id is {pre}ID; this file "
             f"does not change {pre}ID, so check that slot {instance} belongs to the magnetometer you calibrated"]
    notes += axes_note(cal, NAME, axes, f"PX4 applies {pre}* before its rotation {pre}ROT / SENS_BOARD_ROT")
    return nums, units, axes, p, warnings, notes


def to_text(cal: Calibration, units=None, axes=None, instance: int = 0, **_) -> Export:
    """The QGroundControl parameter file (tab-separated, one parameter a line)."""
    nums, units, axes, p, warnings, notes = numbers(cal, units, axes, instance)
    lines = ["# Onboard parameters for Vehicle 1", "#"]
    lines += header_lines(cal, "#", "PX4", EQUATION, units, axes)
    lines += ["# PX4 then rotates the result with CAL_MAGn_ROT (external) or the board rotation (internal).",
              "#", "# Vehicle-Id Component-Id Name Value Type"]
    if "CAL_MAG_COMP_TYP" in nums:
        lines += ["# CAL_MAGn_*COMP: power * COMP is ADDED to the raw field before the offsets; power is the "
                  "battery current in kA (CAL_MAG_COMP_TYP 2: battery_status instance 0, 3: instance 1) or the "
                  "throttle 0..1 (CAL_MAG_COMP_TYP 1)."]
    lines += [f"1\t1\t{k}\t{int(v)}\t{MAV_PARAM_TYPE_INT32}" if k == "CAL_MAG_COMP_TYP" else
              f"1\t1\t{k}\t{num(v)}\t{MAV_PARAM_TYPE_REAL32}" for k, v in nums.items()]
    return Export(NAME, "\n".join(lines) + "\n", nums, units, axes, p, warnings, notes)


def parse(text: str) -> dict:
    """Read ``CAL_MAGn_*`` values back from a parameter file (QGC tab format or ``NAME VALUE``)."""
    out = {}
    for line in text.splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        f = re.split(r"[\t ,]+", line.strip())
        if len(f) >= 5:
            name, value = f[2], f[3]
        elif len(f) >= 2:
            name, value = f[0], f[1]
        else:
            continue
        if re.fullmatch(r"CAL_MAG\d_(" + "|".join(_SUFFIXES + _COMP) + ")|CAL_MAG_COMP_TYP", name):
            try:
                out[name] = float(value)
            except ValueError:
                raise UserError(f"{NAME}: {name} = {value!r} is not a number") from None
    return out


def _instance(nums: dict) -> int:
    found = {int(k[7]) for k in nums if k.startswith("CAL_MAG") and k[7].isdigit()}
    if len(found) != 1:
        raise UserError(f"{NAME}: expected the parameters of one CAL_MAGn slot, found slots {sorted(found)}")
    return found.pop()


def from_numbers(nums: dict):
    """PX4 values as ``(offset, matrix)`` with ``m = matrix (raw - offset)`` (Gauss, PX4's axes)."""
    pre = _prefix(_instance(nums))
    g = {k: nums[pre + k] for k in _SUFFIXES}
    s = np.array([[g["XSCALE"], g["XODIAG"], g["YODIAG"]],
                  [g["XODIAG"], g["YSCALE"], g["ZODIAG"]],
                  [g["YODIAG"], g["ZODIAG"], g["ZSCALE"]]])
    return np.array([g["XOFF"], g["YOFF"], g["ZOFF"]]), s


def motor_from_numbers(nums: dict):
    """``(kind, k)`` of the power compensation: ``k`` in Gauss per amp (or per unit throttle), or None.

    Inverts ``CAL_MAGn_*COMP = -k * (1000 for current in kA, 1 for throttle)``.
    """
    kind = motor.kind_from_code(nums.get("CAL_MAG_COMP_TYP", 0.0), motor.PX4_COMP_TYP, "CAL_MAG_COMP_TYP")
    if kind is None:
        return None
    pre = _prefix(_instance(nums))
    comp = np.array([nums.get(pre + c, 0.0) for c in _COMP])
    return kind, -comp / motor.PX4_UNITS_PER_POWER[kind]


def battery_from_numbers(nums: dict) -> int | None:
    """The ``battery_status`` instance whose current ``CAL_MAG_COMP_TYP`` selects (2: 0, 3: 1), or None."""
    return motor.px4_battery(nums.get("CAL_MAG_COMP_TYP", 0.0))


def apply_target(nums: dict, raw: np.ndarray, power=None) -> np.ndarray:
    """PX4's own correction ``S ((raw + power * COMP) - ofs)`` (without the rotation).

    Parameters
    ----------
    nums : dict
        ``CAL_MAGn_*`` values.
    raw : numpy.ndarray, shape (N, 3) or (3,)
        Raw field, Gauss, in the magnetometer's axes.
    power : numpy.ndarray, shape (N,), optional
        PX4's ``power``: battery current in kA, or throttle 0..1, as
        ``CAL_MAG_COMP_TYP`` selects; left out when ``None``.
    """
    pre = _prefix(_instance(nums))
    raw = np.asarray(raw, float)
    if power is not None and int(round(nums.get("CAL_MAG_COMP_TYP", 0.0))) != 0:
        comp = np.array([nums.get(pre + c, 0.0) for c in _COMP])
        raw = raw + np.multiply.outer(np.asarray(power, float), comp)
    ofs = np.array([nums[pre + "XOFF"], nums[pre + "YOFF"], nums[pre + "ZOFF"]])
    x, y, z = nums[pre + "XSCALE"], nums[pre + "YSCALE"], nums[pre + "ZSCALE"]
    xy, xz, yz = nums[pre + "XODIAG"], nums[pre + "YODIAG"], nums[pre + "ZODIAG"]
    s = np.array([[x, xy, xz], [xy, y, yz], [xz, yz, z]])
    return (raw - ofs) @ s.T
