"""MotionCal serial captures: ASCII ``Raw:ax,ay,az,gx,gy,gz,mx,my,mz`` lines.

PJRC MotionCal's protocol sends nine int16 counts per line: accelerometer
at 8192 counts per g, gyro at 16 counts per deg/s and magnetometer at 10
counts per uT. A capture of the serial port also holds boot messages,
garbage from the baud-rate switch, lines cut in the middle and the
device's ``Cal1:``/``Cal2:`` echoes; every line that is not one complete
``Raw:`` record is skipped and counted.

The protocol fixes the scaling but not the accelerometer sign nor the
magnetometer's axes (the firmware sends the chips' own), so those are left
to detection (``ecompass inspect`` shows them).

A line may start with a terminal's time stamp (``12:34:56.789 -> Raw:...``,
as the Arduino serial monitor writes); when every record has one, ``t`` is
taken from it, otherwise ``t`` is the sample number.
"""
from __future__ import annotations

import re

import numpy as np

from ..errors import UserError
from .align import align, to_recording

ACCEL_COUNTS_PER_G = 8192.0
GYRO_COUNTS_PER_DEG_S = 16.0
MAG_COUNTS_PER_UT = 10.0
CONVENTIONS = {"accel_units": "g", "mag_units": "ut"}

_INT = r"[-+]?\d{1,6}"
# re.ASCII: \s and \d of a str pattern also match control characters such as \x1d and non-ASCII
# digits, which int() then refuses (found by the fuzzer); a serial capture is ASCII.
_RECORD = re.compile(r"Raw:\s*(" + _INT + r"(?:\s*,\s*" + _INT + r"){8})\s*$", re.ASCII)
_STAMP = re.compile(r"^\s*\[?\s*(\d{1,2}):(\d{2}):(\d{2})(?:[.,](\d{1,6}))?\s*\]?\s*(?:->)?\s*Raw:", re.ASCII)
_ECHO = re.compile(r"^\s*Cal[12]:", re.ASCII)


def parse_lines(lines):
    """Parse capture lines.

    Parameters
    ----------
    lines : iterable of str
        The capture, one line each.

    Returns
    -------
    counts : numpy.ndarray, shape (N, 9)
        int16 counts of the complete records, in order.
    stamps : numpy.ndarray, shape (N,)
        Seconds of day from a terminal time stamp, NaN where there is none.
    skipped : dict
        ``garbage`` (lines that are not a record), ``partial`` (a ``Raw:``
        line that is cut or out of the int16 range) and ``echo``
        (``Cal1:``/``Cal2:`` lines), counted.
    """
    rows, stamps = [], []
    skipped = {"garbage": 0, "partial": 0, "echo": 0}
    for line in lines:
        if not line.strip():
            continue
        # A cut line followed by a full record on the same line: the last record counts.
        k = line.rfind("Raw:")
        if k < 0:
            skipped["echo" if _ECHO.match(line) else "garbage"] += 1
            continue
        m = _RECORD.match(line, k)
        if not m:
            skipped["partial"] += 1
            continue
        vals = [int(v) for v in m.group(1).split(",")]
        if any(v < -32768 or v > 32767 for v in vals):
            skipped["partial"] += 1
            continue
        rows.append(vals)
        s = _STAMP.match(line[:k + 4])
        if s:
            frac = s.group(4) or "0"
            stamps.append(int(s.group(1)) * 3600 + int(s.group(2)) * 60 + int(s.group(3)) + int(frac) / 10 ** len(frac))
        else:
            stamps.append(np.nan)
    counts = np.asarray(rows, dtype=float).reshape(-1, 9)
    return counts, np.asarray(stamps, float), skipped


def read_motioncal(path: str, **_ignored):
    """Read a MotionCal serial capture.

    Parameters
    ----------
    path : str
        Text capture of the serial port.

    Returns
    -------
    Recording
        Accelerometer in g, magnetometer in uT, gyro in rad/s.
    """
    try:
        with open(path, "rb") as f:
            blob = f.read()
    except OSError as e:
        raise UserError(f"{path}: cannot read ({e.strerror})") from None
    # Serial captures hold arbitrary bytes at boot; latin-1 decodes every byte.
    text = blob.replace(b"\x00", b"").decode("latin-1")
    lines = re.split(r"\r\n|\r|\n", text)
    counts, stamps, skipped = parse_lines(lines)
    n_skipped = sum(skipped.values())
    if len(counts) == 0:
        raise UserError(f"{path}: no complete MotionCal 'Raw:' line (nine comma-separated integers); "
                        f"{n_skipped} lines skipped")
    accel = counts[:, 0:3] / ACCEL_COUNTS_PER_G
    gyro = np.radians(counts[:, 3:6] / GYRO_COUNTS_PER_DEG_S)
    mag = counts[:, 6:9] / MAG_COUNTS_PER_UT
    has_time = bool(np.all(np.isfinite(stamps))) and len(stamps) > 1
    if has_time:
        # Time of day: unwrap midnight.
        t = stamps + 86400.0 * np.cumsum(np.r_[0, np.diff(stamps) < -43200])
        if np.any(np.diff(t) < 0):
            has_time = False
    if not has_time:
        t = np.arange(len(counts), dtype=float)
    al = align(t, mag, t, accel, gyro)
    notes = [f"{len(counts)} Raw: records; skipped {n_skipped} lines ({skipped['garbage']} garbage or boot text, "
             f"{skipped['partial']} cut or out of range, {skipped['echo']} Cal1:/Cal2: echoes)",
             "scaling from the MotionCal protocol: accel 8192 counts/g, gyro 16 counts/(deg/s), mag 10 counts/uT",
             "the protocol does not fix the accelerometer sign or the magnetometer axes; they are detected "
             "(see ecompass inspect)",
             "time: " + ("the terminal's time stamps" if has_time else "none in the capture (t is the sample number)")]
    info = {"format_detail": "MotionCal serial capture", "topics": {"accel": "Raw:", "mag": "Raw:"},
            "skipped_lines": n_skipped, "skipped": skipped, "notes": notes}
    return to_recording(path, "motioncal", al, CONVENTIONS, info, has_time=has_time)
