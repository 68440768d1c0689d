"""The fleet table: one row per log and magnetometer instance, with fixed columns and types.

Every partition file of the output dataset has this schema, so that the
partitions of several runs (and of resumed runs) read as one table.
"""
from __future__ import annotations

import math

import pyarrow as pa

S, F, I, B, L = pa.string(), pa.float64(), pa.int64(), pa.bool_(), pa.list_(pa.string())

#: (name, type, meaning with units)
COLUMNS = [
    ("file", S, "absolute path of the log"),
    ("hash", S, "SHA-256 of the file's content (the resume key)"),
    ("format", S, "ulog, dataflash, rosbag, motioncal, table"),
    ("instance", I, "magnetometer instance"),
    ("size_bytes", I, "file size"),
    ("vehicle_id", S, "hardware identity (ULog sys_uuid, DataFlash BRD_SERIAL_NUM)"),
    ("system_id", I, "MAVLink system id (MAV_SYS_ID, SYSID_THISMAV)"),
    ("duration_s", F, "magnetometer time span, s"),
    ("samples", I, "magnetometer samples read"),
    ("start_utc", S, "UTC time of the first GPS fix, ISO 8601"),
    ("date", S, "its date, YYYY-MM-DD"),
    ("lat", F, "median GPS latitude, deg"),
    ("lon", F, "median GPS longitude, deg"),
    ("alt_m", F, "median GPS altitude, m"),
    ("gps_source", S, "GPS topic or message used"),
    ("wmm_field_g", F, "World Magnetic Model intensity there and then, G"),
    ("wmm_inclination_deg", F, "WMM inclination, deg, down positive"),
    ("wmm_declination_deg", F, "WMM declination, deg, east positive"),
    ("wmm_model", S, "model and validity"),
    ("field_g", F, "median |m| of the onboard-corrected field, G"),
    ("field_ratio", F, "field_g / wmm_field_g"),
    ("inclination_deg", F, "median measured dip on quasi-static samples, deg"),
    ("inclination_diff_deg", F, "measured - WMM inclination, deg"),
    ("onboard_residual_pct", F, "RMS of |m| - mean of the onboard-corrected field, % of the mean"),
    ("field_change_pct", F, "(99.5th - 0.5th percentile) / 0.5th percentile of |m|, %"),
    ("onboard_offset_x_mg", F, "onboard hard iron b as logged (ArduPilot's OFS negated), mG, body axes"),
    ("onboard_offset_y_mg", F, ""),
    ("onboard_offset_z_mg", F, ""),
    ("onboard_offset_mg", F, "|onboard offsets|, mG"),
    ("onboard_motor_comp", S, "onboard motor compensation as logged: off, current, throttle"),
    ("cal_model", S, "model of the fresh ecompass calibration"),
    ("cal_offset_x_mg", F, "its hard iron b, mG (with the motor fit when there is one)"),
    ("cal_offset_y_mg", F, ""),
    ("cal_offset_z_mg", F, ""),
    ("cal_field_g", F, "its field strength, G"),
    ("cal_residual_pct", F, "its residual, %"),
    ("cal_heading_error_deg", F, "its expected heading error at 30 deg tilt (parameter uncertainty), deg"),
    ("cal_with_motor", B, "the calibration includes the motor-interference fit"),
    ("cal_refused", S, "why no calibration was possible"),
    ("offset_change_mg", F, "|fresh b - onboard b|, mG"),
    ("onboard_heading_deg", F, "RMS heading difference onboard vs fresh static calibration, deg"),
    ("motor_kind", S, "current or throttle"),
    ("motor_source", S, "message the current or throttle came from"),
    ("motor_k_x_mg", F, "interference per amp (or per unit throttle), mG, raw field, body axes"),
    ("motor_k_y_mg", F, ""),
    ("motor_k_z_mg", F, ""),
    ("motor_k_x_sigma_mg", F, "1-sigma uncertainty, same units"),
    ("motor_k_y_sigma_mg", F, ""),
    ("motor_k_z_sigma_mg", F, ""),
    ("motor_max", F, "largest current (A) or throttle"),
    ("motor_hover", F, "hover current (A) or throttle: median while the motors run"),
    ("motor_interference_pct", F, "|M k u_max| / field, %"),
    ("motor_heading_error_deg", F, "worst level heading error from the interference at hover, deg"),
    ("gyro_heading_deg", F, "RMS of heading change - gyro yaw per 1 s window, deg"),
    ("gyro_windows", I, "windows compared"),
    ("check_field_ratio", S, ""), ("check_field_diff_g", S, ""), ("check_inclination_deg", S, ""),
    ("check_offset_mg", S, ""), ("check_offset_max_mg", S, ""), ("check_field_change_pct", S, ""),
    ("check_interference_pct", S, ""), ("check_motor_heading_deg", S, ""), ("check_onboard_heading_deg", S, ""),
    ("check_gyro_heading_deg", S, ""),
    ("verdict", S, "ok, warn, fail or unreadable"),
    ("reasons", L, "why, in words (worst first)"),
    ("notes", L, "what was not checked and why"),
    ("error", S, "the read error of an unreadable log"),
    ("seconds", F, "processing time of the row, s"),
    ("read_s", F, "of which reading (files, telemetry, normalising), s"),
    ("calibrate_s", F, "of which fitting (static calibration, motor interference), s"),
    ("report_s", F, "of which the checks, WMM and grading, s"),
    ("processed_utc", S, "when the row was made"),
]
SCHEMA = pa.schema([(n, t) for n, t, _ in COLUMNS])
NAMES = [n for n, _, _ in COLUMNS]


def _clean(v, t):
    if v is None:
        return None
    if t == F:
        v = float(v)
        return v if math.isfinite(v) else None
    if t == I:
        return int(v)
    if t == B:
        return bool(v)
    if t == L:
        return [str(x) for x in v]
    return str(v)


def to_table(rows: list) -> pa.Table:
    """Rows (dicts) as a table with :data:`SCHEMA`; missing fields are null, NaN is null."""
    cols = {n: [_clean(r.get(n), t) for r in rows] for n, t, _ in COLUMNS}
    return pa.table(cols, schema=SCHEMA)
