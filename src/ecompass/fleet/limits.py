"""The limits behind each fleet verdict, with where each comes from.

Every check gives ``ok``, ``warn`` or ``fail`` and a sentence; a log's verdict
is its worst check (``unreadable`` when the file cannot be read at all). Where
an autopilot has its own threshold it is used and named; where none exists the
limit is ecompass's own and says so. The README table is made from
:data:`LIMITS`.
"""
from __future__ import annotations

#: name -> (warn, fail, unit, source)
LIMITS = {
    "field_ratio": (0.25, 0.35, "abs(measured / WMM - 1)",
                    "ArduPilot LogAnalyzer TestCompass field-change limits (25 % warn, 35 % fail), applied "
                    "to the field strength against the World Magnetic Model"),
    "field_diff_g": (None, 0.20, "abs(measured - WMM), G",
                     "PX4 EKF2_MAG_CHK_STR default (0.2 G): the estimator's strength check against WMM"),
    "inclination_deg": (10.0, 20.0, "abs(measured - WMM), deg",
                        "PX4 EKF2_MAG_CHK_INC default (20 deg) fails; warn at half of it (ecompass)"),
    "offset_mg": (300.0, 500.0, "length of the onboard offsets, mG",
                  "ArduPilot LogAnalyzer TestCompass offset limits (300 warn, 500 fail)"),
    "offset_max_mg": (None, 1800.0, "length of the onboard offsets, mG",
                      "ArduPilot COMPASS_OFFS_MAX default (1800): the pre-arm check refuses the compass"),
    "field_change_pct": (25.0, 35.0, "(max - min) / min of the field strength, %",
                         "ArduPilot LogAnalyzer TestCompass field-change limits, on the onboard-corrected field "
                         "(0.5th-99.5th percentiles)"),
    "interference_pct": (30.0, 60.0, "interference at the largest current / field, %",
                         "ArduPilot compassmot guidance: below 30 % acceptable, 31-60 % grey zone, above 60 % "
                         "unacceptable"),
    "motor_heading_deg": (8.6, 17.2, "worst level heading error from the interference at hover, deg",
                          "PX4 EKF2_HEAD_NOISE default (0.3 rad = 17.2 deg), the heading noise the estimator assumes: "
                          "a bias the motors add at hover beyond it fails; warn at half of it (ecompass)"),
    "onboard_heading_deg": (5.0, 10.0, "RMS heading difference, deg",
                            "ecompass's own: the heading the onboard calibration gives against a fresh ecompass "
                            "calibration of the same log (the calibration no longer holds)"),
    "gyro_heading_deg": (5.0, 15.0, "RMS of (heading change - gyro yaw change) per 1 s window, deg",
                         "ecompass's own: the heading must turn as the gyro does"),
}

ORDER = {"ok": 0, "warn": 1, "fail": 2, "unreadable": 3}


def grade(name: str, value: float) -> str:
    """``ok``, ``warn`` or ``fail`` for a value of check ``name`` (NaN: ``ok``, not checked)."""
    warn, fail, _, _ = LIMITS[name]
    if value != value:          # NaN: not measured
        return "ok"
    if fail is not None and value > fail:
        return "fail"
    if warn is not None and value > warn:
        return "warn"
    return "ok"


def worst(verdicts) -> str:
    v = list(verdicts)
    return max(v, key=ORDER.__getitem__) if v else "ok"


def markdown_table() -> str:
    """The limits as a Markdown table (for the README)."""
    rows = ["| check | warn above | fail above | measured as | source |", "|---|---|---|---|---|"]
    for name, (w, f, unit, src) in LIMITS.items():
        rows.append(f"| `{name}` | {'-' if w is None else w} | {'-' if f is None else f} | {unit} | {src} |")
    return "\n".join(rows)
