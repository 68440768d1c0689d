"""MotionCal (PJRC): the 68-byte calibration packet and the ``Cal1:``/``Cal2:`` lines.

MotionCal's "send calibration" writes 68 bytes to the device: the signature
117, 84; sixteen little-endian float32 values (accelerometer zero-g x3,
gyroscope zero-rate x3, hard-iron offset ``V`` x3 in uT, field strength
``B`` in uT, soft iron ``invW`` as [0][0], [1][1], [2][2], [0][1], [0][2],
[1][2]); then a CRC-16 of the first 66 bytes, low byte first. The CRC is
avr-libc's ``_crc16_update`` (reflected polynomial 0xA001, initial value
0xFFFF, no final xor: the parameters of CRC-16/MODBUS), so the CRC over the
whole 68 bytes is zero. The device stores the values and confirms with a
``Cal1:`` line (the ten offsets and B, three decimals) and a ``Cal2:`` line
(``invW`` row by row, four decimals). The model is ``invW (raw - V)``.
"""
from __future__ import annotations

import re
import struct

import numpy as np

from ..calfile import Calibration
from ..errors import UserError
from .common import (Export, axes_note, check_axes, check_units, field_ut, header_lines, in_target_frame,
                     symmetric_matrix)

NAME = "motioncal"
FLOAT32_MAX = float(np.finfo(np.float32).max)
SUMMARY = "MotionCal's 68-byte calibration packet (CRC-16) and the Cal1:/Cal2: lines (uT, invW (raw - V))"
EQUATION = "m = invW (raw - V), uT"
UNITS = "ut"
DEFAULT_AXES = "sensor"
SIGNATURE = bytes([117, 84])
PACKET_BYTES = 68
_INVW_ORDER = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """avr-libc ``_crc16_update`` over ``data`` (reflected 0xA001, init 0xFFFF)."""
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0xA001 if crc & 1 else crc >> 1
    return crc


def packet(v, b, invw, accel_zerog=(0.0, 0.0, 0.0), gyro_zerorate=(0.0, 0.0, 0.0)) -> bytes:
    """The 68-byte packet MotionCal sends.

    Parameters
    ----------
    v : array_like, shape (3,)
        Hard-iron offset, uT.
    b : float
        Field strength, uT.
    invw : array_like, shape (3, 3)
        Symmetric soft-iron matrix; only its upper triangle is sent.
    accel_zerog, gyro_zerorate : array_like, shape (3,)
        The packet's accelerometer and gyroscope fields (ecompass sends 0).
    """
    invw = np.asarray(invw, float)
    vals = list(accel_zerog) + list(gyro_zerorate) + list(np.asarray(v, float)) + [float(b)]
    vals += [invw[i, j] for i, j in _INVW_ORDER]
    # struct raises OverflowError past float32's range and writes NaN/inf silently: refuse both.
    if not all(np.isfinite(x) and abs(x) < FLOAT32_MAX for x in vals):
        raise UserError(f"{NAME}: a packet value is not a finite float32 (V, B or invW beyond "
                        f"{FLOAT32_MAX:.3g}); the calibration cannot be sent to MotionCal; re-run ecompass calibrate")
    body = SIGNATURE + struct.pack("<16f", *vals)
    crc = crc16(body)
    return body + bytes([crc & 0xFF, crc >> 8])


def decode_packet(data: bytes) -> dict:
    """Values of a 68-byte packet (checks length, signature and CRC).

    Returns
    -------
    dict
        ``V`` (3,), ``B``, ``invW`` (3, 3) symmetric, ``accel_zerog``,
        ``gyro_zerorate`` (3,), as float64 of the packet's float32.
    """
    data = bytes(data)
    if len(data) != PACKET_BYTES:
        raise UserError(f"{NAME}: a calibration packet has {PACKET_BYTES} bytes, this one {len(data)}")
    if data[:2] != SIGNATURE:
        raise UserError(f"{NAME}: the packet does not start with the signature 117, 84")
    if crc16(data) != 0:
        raise UserError(f"{NAME}: the packet's CRC-16 does not match its contents (corrupted)")
    f = struct.unpack("<16f", data[2:66])
    invw = np.zeros((3, 3))
    for (i, j), x in zip(_INVW_ORDER, f[10:16]):
        invw[i, j] = invw[j, i] = x
    return {"V": np.array(f[6:9], float), "B": float(f[9]), "invW": invw,
            "accel_zerog": np.array(f[0:3], float), "gyro_zerorate": np.array(f[3:6], float)}


def numbers(cal: Calibration, units=None, axes=None, **_):
    """``V``, ``B`` and ``invW`` for ``cal`` (see :func:`ecompass.export.px4.numbers`)."""
    units = check_units(NAME, units, UNITS, UNITS)
    axes = check_axes(axes, DEFAULT_AXES)
    v, m, p = in_target_frame(cal, units, axes)
    invw, warnings = symmetric_matrix(NAME, m, "the packet carries only six soft-iron values")
    b = field_ut(cal, NAME, warnings)
    notes = [f"{NAME}: the packet's accelerometer and gyroscope offsets are sent as 0 "
             "(ecompass calibrates the magnetometer only); a device that stores them overwrites its own"]
    notes += axes_note(cal, NAME, axes, "MotionCal works on the raw values the device prints")
    return {"V": v, "B": float(b), "invW": invw}, units, axes, p, warnings, notes


def cal_lines(nums: dict) -> list:
    """The ``Cal1:`` and ``Cal2:`` lines a device prints for these values (its own precision)."""
    v, b, w = np.asarray(nums["V"], float), float(nums["B"]), np.asarray(nums["invW"], float)
    cal1 = "Cal1:" + ",".join(f"{x:.3f}" for x in [0.0] * 6 + list(v) + [b])
    cal2 = "Cal2:" + ",".join(f"{x:.4f}" for x in w.ravel())
    return [cal1, cal2]


def to_text(cal: Calibration, units=None, axes=None, **_) -> Export:
    """The packet as hex, its layout, and the confirmation lines."""
    nums, units, axes, p, warnings, notes = numbers(cal, units, axes)
    pkt = packet(nums["V"], nums["B"], nums["invW"])
    lines = header_lines(cal, "#", "MotionCal", EQUATION, units, axes)
    lines += [
        "# 68-byte calibration packet, little-endian float32, as MotionCal sends it to the device:",
        "#   bytes  0-1   signature 117, 84",
        "#   bytes  2-13  accelerometer zero-g offsets (3 float32, sent as 0)",
        "#   bytes 14-25  gyroscope zero-rate offsets (3 float32, sent as 0)",
        "#   bytes 26-37  hard-iron offset V (3 float32, uT)",
        "#   bytes 38-41  field strength B (float32, uT)",
        "#   bytes 42-65  soft iron invW [0][0], [1][1], [2][2], [0][1], [0][2], [1][2] (6 float32)",
        "#   bytes 66-67  CRC-16 of bytes 0-65 (reflected 0xA001, init 0xFFFF), low byte first",
        "# Binary file: grep ^packet_hex THIS_FILE | cut -d' ' -f2 | xxd -r -p > cal.bin",
        f"packet_hex: {pkt.hex()}",
        f"crc16: 0x{pkt[66] | (pkt[67] << 8):04x}",
        "# The device confirms with these lines (its sketch prints 3 and 4 decimals):",
    ]
    lines += cal_lines(nums)
    lines += ["# Full-precision values:",
              "# V = [" + ", ".join(repr(float(x)) for x in nums["V"]) + "]",
              f"# B = {float(nums['B'])!r}",
              "# invW = [" + ", ".join("[" + ", ".join(repr(float(x)) for x in row) + "]"
                                      for row in np.asarray(nums["invW"])) + "]"]
    out = Export(NAME, "\n".join(lines) + "\n", nums, units, axes, p, warnings, notes)
    out.packet = pkt
    return out


def parse(text: str) -> dict:
    """Values back from the export: the packet if present, else the ``Cal1:``/``Cal2:`` lines."""
    mt = re.search(r"^packet_hex:\s*([0-9a-fA-F]+)\s*$", text, re.M)
    if mt:
        return decode_packet(bytes.fromhex(mt.group(1)))
    c1 = re.search(r"^Cal1:([^\n]*)$", text, re.M)
    c2 = re.search(r"^Cal2:([^\n]*)$", text, re.M)
    if not (c1 and c2):
        raise UserError(f"{NAME}: no packet_hex line and no Cal1:/Cal2: lines found")
    try:
        a = [float(x) for x in c1.group(1).split(",")]
        w = [float(x) for x in c2.group(1).split(",")]
    except ValueError:
        raise UserError(f"{NAME}: Cal1:/Cal2: lines must hold comma-separated numbers") from None
    if len(a) != 10 or len(w) != 9:
        raise UserError(f"{NAME}: Cal1: needs 10 values and Cal2: 9, found {len(a)} and {len(w)}")
    return {"V": np.array(a[6:9]), "B": a[9], "invW": np.array(w).reshape(3, 3),
            "accel_zerog": np.array(a[0:3]), "gyro_zerorate": np.array(a[3:6])}


def from_numbers(nums: dict):
    """``(offset, matrix)`` with ``m = matrix (raw - offset)`` (uT, MotionCal's axes)."""
    return np.asarray(nums["V"], float), np.asarray(nums["invW"], float)


def apply_target(nums: dict, raw: np.ndarray) -> np.ndarray:
    """MotionCal's and the device's correction ``invW (raw - V)``, uT."""
    return (np.asarray(raw, float) - np.asarray(nums["V"], float)) @ np.asarray(nums["invW"], float).T
