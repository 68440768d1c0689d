"""Human-readable calibration and heading reports."""
from __future__ import annotations

import numpy as np

from .calfile import Calibration


def _vec(v, fmt="{:+.5f}"):
    return "[" + ", ".join(fmt.format(x) for x in v) + "]"


def calibration_report(cal: Calibration, residual_before_pct: float | None = None,
                       messages: list | None = None, verbose: bool = False) -> str:
    """Short report: samples, offset and matrix, field, residual, conventions, quality.

    The model-selection log (``selection:`` lines) is printed only with
    ``verbose``; it is always kept in the calibration file's ``quality``.
    """
    lines = []
    for m in messages or []:
        lines.append("note: " + m)
    lines.append(f"model: {cal.model}    samples used: {cal.samples}")
    ex = cal.extra or {}
    gyro_rank = ex.get("gyro_model_check") or {}
    if cal.model == "none" and gyro_rank.get("used") == "none" and gyro_rank.get("fit_choice") != "none":
        lines.append(f"model none: no correction makes the field agree better with the gyro (the fit chose "
                     f"{gyro_rank['fit_choice']}, see model (gyro) below); the calibration is the identity")
    elif cal.model == "none" and not (ex.get("identity_bound") or {}).get("determined", True):
        b = ex["identity_bound"]
        lines.append(f"model none: these samples cannot determine even an offset (the {b['from']} fit is "
                     f"uncertain by {b['uncertainty_level_deg']:.1f} deg of heading at level); the calibration "
                     "is the identity for want of data, not shown to be right: record more samples, turning "
                     "the sensor through every orientation")
    elif cal.model == "none":
        lines.append("model none: no correction fits held-out samples better than the raw readings "
                     "(they are already calibrated); the calibration is the identity")
    if ex.get("aligned"):
        lines.append(f"alignment: M includes a magnetometer-to-accelerometer rotation of "
                     f"{ex.get('alignment_deg', float('nan')):.2f} deg (M = R S)")
    lines.append("apply: m_cal = M (m_raw - b)")
    lines.append(f"offset b [G]: {_vec(cal.offset)}")
    mat = np.asarray(cal.matrix)
    for i, row in enumerate(mat):
        lines.append(("matrix M:     " if i == 0 else "              ") + _vec(row, "{:+.5f}"))
    lines.append(f"field strength: {cal.field_strength:.4f} G ({cal.field_strength * 100:.2f} uT)")
    if residual_before_pct is not None:
        lines.append(f"residual: {residual_before_pct:.2f} % before -> {cal.residual_pct:.2f} % after "
                     "(RMS of |m| - mean, relative to the mean)")
    else:
        lines.append(f"residual: {cal.residual_pct:.2f} % (RMS of |m| - mean, relative to the mean)")
    lines.append("conventions: " + "; ".join(cal.conventions.describe()))
    q = cal.quality or {}
    hidden = 0
    for line in q.get("report_lines", []):
        if line.startswith("selection:") and not verbose:
            hidden += 1
            continue
        lines.append(line)
    if hidden:
        lines.append(f"({hidden} lines of model-selection detail: add --verbose, or see 'quality' in the file)")
    return "\n".join(lines) + "\n"
