"""Motor-interference parameters for ArduPilot and PX4, each in its own units, axes and sign.

ecompass's model (``ecompass calibrate --motor``, ``details.motor`` in the
calibration file) is ``m_cal = M (m_raw - b - k u)`` in body axes, with ``k`` in
Gauss per amp (``u`` = battery current) or Gauss per unit throttle (``u`` in 0..1).

ArduPilot (``AP_Compass_Backend::correct_field``) adds its motor offset *after*
the soft-iron matrix, to the corrected field, in milligauss and body axes::

    mag = D * SCALE * (raw + OFS) + COMPASS_MOT * u      # u: current (A) or throttle (0..1)

``COMPASS_MOTCT`` is 1 for throttle and 2 for current. So ``COMPASS_MOT = -D k``
(in mG per amp, or mG at full throttle): the sign is minus, and the vector is
in corrected-field units (ArduPilot's ``compassmot`` measures it on the final
field for the same reason).

PX4 (``calibration::Magnetometer::Correct``) adds its power compensation to the
raw reading, in the magnetometer's own axes, before the offsets::

    mag = R * S * ((raw + power * CAL_MAGn_COMP) - OFF)

with ``power`` the battery current in kA (``CAL_MAG_COMP_TYP`` 2: ``battery_status``
instance 0, 3: instance 1) or the throttle in 0..1 (``CAL_MAG_COMP_TYP`` 1). The fit
records which battery its current came from (``details.motor.battery``, ``calibrate
--battery``): battery 1 is written as 3; ArduPilot's ``COMPASS_MOTCT`` 2 takes the
first battery monitor's current, so a fit on another battery is refused there.

ArduPilot's per-motor compensation (``Compass_PerMotor``: ``COMPASS_PMOT_EN``,
``COMPASS_PMOT_EXP``, ``COMPASS_PMOT1..4_X/Y/Z``) replaces ``COMPASS_MOT`` on the first
compass when enabled::

    mag = D * SCALE * (raw + OFS) + sum_i COMPASS_PMOTi * (out_i * V) ** COMPASS_PMOT_EXP

with ``out_i`` motor i's output 0..1, ``V`` the (low-passed) battery voltage and
``COMPASS_PMOTi`` in mG per unit of that power, in body axes. It needs a fit per motor on
each motor's output, which ecompass does not make (one current or throttle per sample):
no ``COMPASS_PMOT*`` is written, and ``COMPASS_PMOT_EN`` is written as 0 with a
``COMPASS_MOT`` fit of the first compass, so that ArduPilot applies it. So
``CAL_MAGn_XCOMP/YCOMP/ZCOMP = -1000 k`` in G/kA for current (``-k`` in G for
throttle), in sensor axes. (PX4's parameter text says "body frame"; the code adds
it before ``R``: with an identity rotation the two agree.)
"""
from __future__ import annotations

import numpy as np

from ..calfile import Calibration
from ..conventions import parse_axes
from ..errors import UserError

#: ArduPilot COMPASS_MOTCT values.
ARDUPILOT_MOTCT = {"throttle": 1, "current": 2}
#: PX4 CAL_MAG_COMP_TYP values (current: battery_status instance 0).
PX4_COMP_TYP = {"throttle": 1, "current": 2}
#: PX4 CAL_MAG_COMP_TYP of a current by battery_status instance.
PX4_CURRENT_TYP = {0: 2, 1: 3}
#: PX4's ``power``: current in kA (so 1000 A per unit), throttle as is.
PX4_UNITS_PER_POWER = {"current": 1000.0, "throttle": 1.0}


def motor_of(cal: Calibration) -> dict | None:
    """The calibration's motor interference (``details.motor``), or None; validated."""
    m = (cal.extra or {}).get("motor")
    if not m:
        return None
    kind = m.get("kind")
    k = np.asarray(m.get("k_gauss_per_unit", []), float)
    if kind not in ARDUPILOT_MOTCT or k.shape != (3,) or not np.all(np.isfinite(k)):
        raise UserError("calibration field 'details.motor' must have kind current|throttle and "
                        "k_gauss_per_unit as 3 finite numbers; re-create it with ecompass calibrate --motor")
    battery = m.get("battery")
    if battery is not None and (kind != "current" or not isinstance(battery, int) or battery < 0):
        raise UserError("calibration field 'details.motor.battery' must be a battery instance (0, 1, ...) of a "
                        "current fit; re-create it with ecompass calibrate --motor current --battery N")
    return {"kind": kind, "k": k, "battery": battery, "source": m.get("source") or "the log's battery current"}


def ardupilot_names(instance: int = 0) -> list:
    """``COMPASS_MOT_X..`` names of compass ``instance`` (``COMPASS_MOT2_*``, ``COMPASS_MOT3_*``)."""
    n = "" if instance == 0 else str(instance + 1)
    return [f"COMPASS_MOT{n}_{a}" for a in "XYZ"]


def ardupilot_numbers(cal: Calibration, d: np.ndarray, instance: int = 0, p: np.ndarray | None = None) -> dict:
    """``COMPASS_MOTCT`` and ``COMPASS_MOT*_X/Y/Z`` for ``cal`` (empty without a motor fit).

    Parameters
    ----------
    cal : Calibration
    d : numpy.ndarray, shape (3, 3)
        The matrix ArduPilot applies (``D`` of the export, in its axes).
    instance : int
        Compass 0..2.
    p : numpy.ndarray, shape (3, 3), optional
        ``body = p @ target_axes`` (identity: body axes, ArduPilot's default).
    """
    m = motor_of(cal)
    if m is None:
        return {}
    if m["battery"] not in (None, 0):
        raise UserError(f"ArduPilot's COMPASS_MOTCT 2 takes the first battery monitor's current, but this "
                        f"interference was fitted on battery {m['battery']} ({m['source']}): refit with "
                        "calibrate --motor current --battery 0, or export to PX4 (CAL_MAG_COMP_TYP 3 takes "
                        "battery_status instance 1)")
    k = (np.eye(3) if p is None else np.asarray(p, float)).T @ m["k"]
    mot = -(np.asarray(d, float) @ k) * 1000.0          # G -> mG, added after D
    out = {"COMPASS_MOTCT": float(ARDUPILOT_MOTCT[m["kind"]])}
    out.update({k: float(v) for k, v in zip(ardupilot_names(instance), mot)})
    if instance == 0:
        out["COMPASS_PMOT_EN"] = 0.0        # per-motor compensation would replace COMPASS_MOT on compass 1
    return out


def px4_names(instance: int = 0) -> list:
    return [f"CAL_MAG{instance}_{a}COMP" for a in "XYZ"]


def px4_numbers(cal: Calibration, axes: str, instance: int = 0) -> dict:
    """``CAL_MAG_COMP_TYP`` and ``CAL_MAGn_X/Y/ZCOMP`` for ``cal`` (empty without a motor fit).

    Parameters
    ----------
    cal : Calibration
    axes : {"body", "sensor"}
        The export's axes (PX4 default: sensor).
    instance : int
        Calibration slot 0..3.
    """
    m = motor_of(cal)
    if m is None:
        return {}
    p = parse_axes(cal.conventions.mag_axes, "mag_axes") if axes == "sensor" else np.eye(3)
    k = p.T @ m["k"]                                          # target axes, Gauss per unit
    comp = -k * PX4_UNITS_PER_POWER[m["kind"]]
    typ = PX4_COMP_TYP[m["kind"]]
    if m["kind"] == "current" and m["battery"] is not None:
        if m["battery"] not in PX4_CURRENT_TYP:
            raise UserError(f"PX4 compensates with the current of battery_status instance 0 or 1 only "
                            f"(CAL_MAG_COMP_TYP 2 or 3), but this interference was fitted on battery "
                            f"{m['battery']} ({m['source']}): refit with calibrate --motor current --battery 0")
        typ = PX4_CURRENT_TYP[m["battery"]]
    out = {"CAL_MAG_COMP_TYP": float(typ)}
    out.update({k_: float(v) for k_, v in zip(px4_names(instance), comp)})
    return out


def px4_battery(code: float) -> int | None:
    """The ``battery_status`` instance a ``CAL_MAG_COMP_TYP`` value takes its current from (None: no current)."""
    c = int(round(code))
    return next((b for b, t in PX4_CURRENT_TYP.items() if t == c), None)


def kind_from_code(code: float, table: dict, name: str) -> str | None:
    """``"current"``/``"throttle"`` from a COMPASS_MOTCT / CAL_MAG_COMP_TYP value (None for 0)."""
    c = int(round(code))
    if c == 0:
        return None
    if c == 3 and name == "CAL_MAG_COMP_TYP":
        return "current"                    # battery 1
    for k, v in table.items():
        if v == c:
            return k
    raise UserError(f"{name} = {code:g} is not a compensation type ecompass knows "
                    f"({', '.join(f'{v}: {k}' for k, v in table.items())})")
