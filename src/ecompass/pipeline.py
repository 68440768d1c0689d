"""The whole path in library form: read, normalise, fit, apply, heading.

The CLI calls these; they hold the only copy of the flow so scripts and the
command line give the same numbers.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import io
from .apply import apply_calibration
from .calfile import Calibration
from .fit import fit_calibration, valid_rows
from .heading import heading_deg, roll_pitch_deg
from .normalise import Normalised, normalise

CONVENTION_KEYS = ("accel_convention", "mag_units", "accel_units", "accel_axes", "mag_axes", "frame")
READER_KEYS = ("instance", "imu_topic", "mag_topic")


def split_options(options: dict):
    """Separate convention options from reader options (``None`` = not given)."""
    conv = {k: options.get(k) for k in CONVENTION_KEYS if options.get(k) is not None}
    rd = {k: options.get(k) for k in READER_KEYS if options.get(k) is not None}
    return conv, rd


def load_normalised(path: str, inclination_deg: float | None = None, **options) -> tuple[Normalised, object]:
    """Read ``path`` and normalise it; returns ``(normalised, recording)``."""
    conv, rd = split_options(options)
    rec = io.read(path, **rd)
    norm = normalise(rec, inclination_deg=inclination_deg, **conv)
    return norm, rec


@dataclass
class CalibrationRun:
    calibration: Calibration
    residual_before_pct: float
    messages: list = field(default_factory=list)
    normalised: Normalised | None = None


def calibrate(norm: Normalised, model: str = "full", field_strength: float | None = None,
              messages: list | None = None) -> CalibrationRun:
    """Fit a calibration to normalised data and wrap it with its conventions."""
    res = fit_calibration(norm.down, norm.mag, model=model, field_strength=field_strength)
    cal = Calibration(offset=res.offset, matrix=res.matrix, model=res.model,
                      conventions=norm.conventions, field_strength=res.field_strength,
                      residual_pct=res.residual_pct, samples=res.samples,
                      quality=dict(res.quality, residual_before_pct=res.residual_before_pct,
                                   rejected=res.rejected),
                      extra=res.details)
    return CalibrationRun(cal, res.residual_before_pct, list(messages or norm.messages), norm)


@dataclass
class HeadingResult:
    t: np.ndarray
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    heading_deg: np.ndarray
    unusable: int

    def columns(self) -> dict:
        return {"t": self.t, "roll_deg": self.roll_deg, "pitch_deg": self.pitch_deg,
                "heading_deg": self.heading_deg}


def compute_heading(norm: Normalised, cal: Calibration | None = None) -> HeadingResult:
    """Roll, pitch and magnetic heading for every row (NaN where unusable)."""
    mag = norm.mag if cal is None else apply_calibration(norm.mag, cal.offset, cal.matrix)
    h = heading_deg(norm.down, mag)
    roll, pitch = roll_pitch_deg(norm.down, norm.conventions.frame)
    bad = ~valid_rows(norm.down, mag) | ~np.isfinite(h)
    h = np.where(bad, np.nan, h)
    roll = np.where(np.all(np.isfinite(norm.down), axis=1), roll, np.nan)
    return HeadingResult(norm.t, roll, pitch, h, int(bad.sum()))


def format_csv(columns: dict, precision: dict | None = None) -> str:
    """Columns (name -> 1-D array) as CSV text; NaN is written as ``nan``."""
    names = list(columns)
    precision = precision or {}
    arrs = [np.asarray(columns[n], float) for n in names]
    fmts = ["%." + str(precision.get(n, 4 if n != "t" else 6)) + "f" for n in names]
    import io as _io

    buf = _io.StringIO()
    buf.write(",".join(names) + "\n")
    if arrs and len(arrs[0]):
        np.savetxt(buf, np.column_stack(arrs), delimiter=",", fmt=fmts)
    return buf.getvalue()
