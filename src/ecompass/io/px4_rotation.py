"""PX4's sensor-orientation enum (``CAL_MAGn_ROT``, ``CAL_ACCn_ROT``, ``SENS_BOARD_ROT``).

PX4 stores how a sensor is mounted as an index into a fixed list of
roll/pitch/yaw triples (degrees). The rotation matrix of an entry is the
Z-Y-X Euler direction-cosine matrix ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``
and PX4 rotates a reading from the sensor (board) frame into the body
(airframe, FRD) frame as ``v_body = R @ v_sensor``. For example
``ROTATION_YAW_90`` (2) turns a sensor reading along its +x axis into body
+y: the sensor's x axis points to the vehicle's right.

The numbering below is the one PX4 has used since about v1.12 (48 entries,
0..47). Entries 0..25 have not changed since they were introduced; older
releases numbered the entries from 26 on differently, so for those values
the reader says so in its notes.
"""
from __future__ import annotations

import numpy as np

#: ``index: (name, roll_deg, pitch_deg, yaw_deg)``.
ROTATIONS: dict[int, tuple[str, float, float, float]] = {}


def _add(index: int, roll: float, pitch: float, yaw: float, name: str | None = None) -> None:
    if name is None:
        parts = [f"{axis}_{int(v)}" for axis, v in (("ROLL", roll), ("PITCH", pitch), ("YAW", yaw)) if v]
        name = "ROTATION_" + ("_".join(parts) if parts else "NONE")
    ROTATIONS[index] = (name, float(roll), float(pitch), float(yaw))


# Yaw only, 45-degree steps: 0..7.
for _i in range(8):
    _add(_i, 0, 0, 45 * _i)
# Upside down (roll 180) with yaw steps, with pitch 180 taking slot 12.
for _i, _yaw in zip((8, 9, 10, 11, 13, 14, 15), (0, 45, 90, 135, 225, 270, 315)):
    _add(_i, 180, 0, _yaw)
_add(12, 0, 180, 0)
# On its side (roll 90 / 270) with yaw 0..135: 16..23.
for _i, (_roll, _yaw) in enumerate([(r, y) for r in (90, 270) for y in (0, 45, 90, 135)], start=16):
    _add(_i, _roll, 0, _yaw)
for _i, (_r, _p, _y) in enumerate([
        (0, 90, 0), (0, 270, 0), (0, 180, 90), (0, 180, 270),          # 24..27
        (90, 90, 0), (180, 90, 0), (270, 90, 0),                      # 28..30
        (90, 180, 0), (270, 180, 0),                                  # 31..32
        (90, 270, 0), (180, 270, 0), (270, 270, 0),                   # 33..35
        (90, 180, 90), (90, 0, 270), (90, 68, 293),                   # 36..38
        (0, 315, 0), (90, 315, 0),                                    # 39..40
        (270, 0, 180), (270, 0, 270),                                 # 41..42
        (0, 90, 180), (0, 9, 180), (0, 45, 0),                        # 43..45
        (270, 0, 225), (270, 0, 315)], start=24):                     # 46..47
    _add(_i, _r, _p, _y)

#: First index whose meaning differs between PX4 releases.
FIRST_VERSION_DEPENDENT = 26


def rotation_name(index: int) -> str:
    """PX4's name of a rotation index, e.g. ``2 -> "ROTATION_YAW_90"``.

    Parameters
    ----------
    index : int
        Value of a ``*_ROT`` parameter.

    Returns
    -------
    str
        The name, or ``"unknown rotation <index>"``.
    """
    entry = ROTATIONS.get(int(index))
    return entry[0] if entry else f"unknown rotation {index}"


def rotation_matrix(index: int) -> np.ndarray:
    """Sensor-to-body rotation matrix of a PX4 rotation index.

    Parameters
    ----------
    index : int
        Value of ``CAL_MAGn_ROT`` / ``CAL_ACCn_ROT`` / ``SENS_BOARD_ROT``
        (0..47).

    Returns
    -------
    numpy.ndarray, shape (3, 3)
        ``R`` with ``v_body = R @ v_sensor`` (dimensionless).

    Raises
    ------
    KeyError
        For an index outside the table (the caller turns it into a note).
    """
    _, roll, pitch, yaw = ROTATIONS[int(index)]
    r, p, y = np.radians([roll, pitch, yaw])
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    m = rz @ ry @ rx
    # cos(90 deg) is 6e-17 in floating point: snap those so a quarter turn is an
    # exact signed permutation (repeated samples stay bit-identical).
    m[np.abs(m) < 1e-12] = 0.0
    m[np.abs(np.abs(m) - 1.0) < 1e-12] = np.sign(m[np.abs(np.abs(m) - 1.0) < 1e-12])
    return m
