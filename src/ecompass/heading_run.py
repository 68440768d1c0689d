"""The ``heading`` flow: calibrated field, then fused or per-sample orientation.

With a gyro (``fusion="auto"`` or ``"vqf"``) the orientation comes from
:func:`ecompass.fusion.fuse` at the IMU rate; without one it is the
per-sample (static) compass, and the notes say how much of the recording
is not quasi-static and so has a wrong tilt and heading.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import quaternion as quat
from .conventions import STANDARD_GRAVITY, AccelConvention, AccelUnits, parse_axes
from .errors import UserError
from .median import median
from .fusion import (DIP_TOLERANCE_DEG, NORM_TOLERANCE, FusionResult, dip_deg, dip_of_rows_deg, fuse, span_list,
                     spans)
from .normalise import Normalised
from .rows import RowSizes, row_finite
from .segment_calibration import calibrated_field

from .names import FUSION_CHOICES  # noqa: E402 (the command line reads it without loading numpy)
#: |a| further than this from 1 g (g) is not quasi-static: the accelerometer's tilt is wrong there.
QUASI_STATIC_TOL_G = 0.05
#: Bits of the fused heading's ``heading_flags`` column (README, "Output columns"): the online filter is
#: still settling after its start or a restart after a gap (:data:`ecompass.fusion.ONLINE_SETTLE_S`) ...
FLAG_SETTLING = 1
#: ... the row has no gyro reading of its own: an applied --gyro-offset moved it past the gyro table's
#: first or last reading, which is held there (:func:`ecompass.gyro_conventions.held_rows`).
FLAG_GYRO_HELD = 2


@dataclass
class HeadingRun:
    """What ``heading`` computed, for writing and for reports.

    Attributes
    ----------
    t, roll_deg, pitch_deg, heading_deg : numpy.ndarray, shape (N,)
        Seconds and degrees (heading of body +x, clockwise from magnetic north).
    q : numpy.ndarray, shape (N, 4)
        Body-to-earth quaternion, Hamilton, scalar first, in ``earth``.
    mag_disturbed : numpy.ndarray of bool, shape (N,)
    static_heading_deg : numpy.ndarray, shape (N,)
        Per-sample heading from the accelerometer and calibrated magnetometer.
    earth : str
    method : str
        ``vqf-offline``, ``vqf-online`` or ``per-sample``.
    fusion : FusionResult or None
    gyro : ecompass.gyro_conventions.GyroConventions or None
    quasi_static_fraction : float
        Share of samples with ``|a|`` within :data:`QUASI_STATIC_TOL_G` of 1 g.
    messages : list of str
    flags : numpy.ndarray of uint8, shape (N,), or None
        The fused heading's ``heading_flags`` bits (:data:`FLAG_SETTLING`, :data:`FLAG_GYRO_HELD`) when
        some row has one; the column is written only then.
    """

    t: np.ndarray
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    heading_deg: np.ndarray
    q: np.ndarray
    mag_disturbed: np.ndarray
    static_heading_deg: np.ndarray
    earth: str
    method: str
    fusion: FusionResult | None = None
    gyro: object = None
    quasi_static_fraction: float = float("nan")
    messages: list = field(default_factory=list)
    field_ref_g: float = float("nan")
    inclination_ref_deg: float = float("nan")
    time_name: str = "t"
    flags: np.ndarray | None = None

    @property
    def unusable(self) -> int:
        return int((~np.isfinite(self.heading_deg)).sum())

    def disturbed_spans(self) -> list:
        """``[(t_start, t_end), ...]`` seconds where the magnetometer is flagged disturbed."""
        return spans(self.t, self.mag_disturbed)

    def columns(self) -> dict:
        cols = {self.time_name: self.t, "roll_deg": self.roll_deg, "pitch_deg": self.pitch_deg,
                "heading_deg": self.heading_deg, "qw": self.q[:, 0], "qx": self.q[:, 1],
                "qy": self.q[:, 2], "qz": self.q[:, 3], "mag_disturbed": self.mag_disturbed.astype(float)}
        if self.flags is not None:
            cols["heading_flags"] = self.flags.astype(float)      # written as integers, as mag_disturbed
        return cols


def heading_flags(n: int, settling=None, held=None):
    """The ``heading_flags`` bits of ``n`` fused rows, or None when no row has one (no column then).

    Parameters
    ----------
    n : int
        Rows.
    settling, held : numpy.ndarray of bool, shape (n,), optional
        Rows still settling (:data:`FLAG_SETTLING`) and rows on a held gyro reading (:data:`FLAG_GYRO_HELD`).

    Returns
    -------
    numpy.ndarray of uint8, shape (n,), or None
    """
    flags = np.zeros(n, np.uint8)
    for bit, rows in ((FLAG_SETTLING, settling), (FLAG_GYRO_HELD, held)):
        if rows is not None:
            flags[rows] |= bit
    return flags if flags.any() else None


def _flags_note(t, flags) -> str:
    """What ``heading_flags`` marks, with each bit's rows and spans (seconds)."""
    parts = []
    for bit, what in ((FLAG_SETTLING, "the online filter still settling after its start or a restart"),
                      (FLAG_GYRO_HELD, "no gyro reading of its own (the table's end reading held)")):
        on = (flags & bit) != 0
        k = int(np.count_nonzero(on))
        if k:
            parts.append(f"{bit}: {what}, {k} rows ({span_list(spans(t, on, merge_gap_s=0.0))})")
    return ("heading_flags (a bit field; 0 where the fused heading is as good as the rest): " + "; ".join(parts)
            + "; treat flagged rows as less right than the notes say of the recording")


def fusion_available() -> bool:
    """Whether the fusion filter (the ``vqf`` package, the ``fusion`` extra) can be imported."""
    import importlib.util

    return importlib.util.find_spec("vqf") is not None


def imu_body(rec, norm: Normalised):
    """The recording's full-rate IMU stream in body axes: ``(t, down_g, gyro_file_units)`` or None."""
    imu = getattr(rec, "imu", None)
    if imu is None or imu.gyro is None or len(imu.t) < 2:
        return None
    c = norm.conventions
    pa = parse_axes(c.accel_axes)
    acc = imu.accel @ pa.T
    if c.accel_units == AccelUnits.MPS2.value:
        acc = acc / STANDARD_GRAVITY
    down = acc if c.accel_convention == AccelConvention.GRAVITY.value else -acc
    return imu.t, down, imu.gyro


def _describe_disturbance(t, flag, what="magnetometer flagged disturbed", no_sample=None, held="") -> str:
    """The share and spans of ``flag``; rows in ``no_sample`` (no magnetometer reading) are said apart,
    since a slower magnetometer is no disturbance."""
    have = ~no_sample if no_sample is not None and no_sample.any() else None
    sp = spans(t, flag if have is None else flag & have)
    shown = f" ({span_list(sp, 6)})" if sp else ""
    if have is None:
        return f"{what}: {100 * np.mean(flag):.1f} % of samples{shown}"
    share = 100 * np.count_nonzero(flag & have) / max(1, np.count_nonzero(have))
    return (f"magnetometer: {100 * np.mean(no_sample):.1f} % of rows have no reading (NaN: a slower "
            f"magnetometer or gaps{held}; mag_disturbed is 1 there); {what}: {share:.1f} % of the rows "
            f"with one{shown}")


def wants_fusion(path: str, fusion: str, gyro_path: str | None, options: dict) -> bool:
    """Whether ``heading`` takes the fused (whole-file) path: a gyro is given or in the file, and fusion is on."""
    if fusion == "off":
        return False
    if gyro_path or fusion == "vqf":
        return True
    from . import io, pipeline

    _, rd = pipeline.split_options(options)
    first = next(io.iter_chunks(path, rows=2000, **rd), None)
    return first is not None and first.gyro is not None


def run_heading(norm: Normalised, rec, cal=None, fusion: str = "auto", earth: str = "ned", mode: str = "offline",
                gyro=None, gyro_units: str | None = None, gyro_axes: str | None = None,
                gyro_offset="auto", inclination_deg: float | None = None,
                references: tuple | None = None, apply_cal: str = "auto", rows_later: bool = False):
    """Orientation and heading for every row of a normalised recording.

    Parameters
    ----------
    norm : Normalised
    rec : ecompass.recording.Recording or None
        The raw recording (its gyro, and its full-rate IMU stream when it has
        one); None for the per-sample heading of a chunk.
    cal : Calibration, optional
    fusion : {"auto", "vqf", "off"}
        ``auto`` fuses when there is a gyro.
    earth : {"ned", "enu"}
    mode : {"offline", "online"}
    gyro : numpy.ndarray, shape (N, 3), optional
        A gyro for the same rows from elsewhere (``--gyro FILE``), file axes and units.
    gyro_units : {"auto", "rad/s", "deg/s"}, optional
    gyro_axes : str, optional
        Axis map of the gyro (default: the accelerometer's).
    gyro_offset : "auto", "off" or float
        Seconds.
    inclination_deg : float, optional
        Reference inclination for the disturbance test (degrees, down positive).
    references : tuple (field_g, inclination_deg), optional
        Per-sample path: the disturbance test's references to hold (a later
        chunk of a file uses the first chunk's).
    apply_cal : {"auto", "always"}
        Fused path: ``auto`` applies the calibration in each calibrated span
        only where it makes the field agree better with the gyro
        (:mod:`ecompass.calibration_gyro_check`); ``always`` applies it throughout.
    rows_later : bool
        Per-sample path: return a :class:`PerSampleRun` whose rows the caller computes block by block
        (the fused path always returns a :class:`HeadingRun`).

    Returns
    -------
    HeadingRun, or PerSampleRun (``rows_later`` on the per-sample path)
    """
    from .gyro_conventions import resolve_gyro

    if fusion not in FUSION_CHOICES:
        raise UserError(f"--fusion {fusion!r}: use one of {'|'.join(FUSION_CHOICES)}")
    if earth not in quat.EARTH_FRAMES:
        raise UserError(f"--earth {earth!r}: use ned or enu")
    if apply_cal not in ("auto", "always"):
        raise UserError(f"--apply-cal {apply_cal!r}: use auto or always")
    msgs = []
    mag_finite = row_finite(norm.mag)     # the recorded field's finite rows: for the segments, the check, the notes
    mag, usable, seg_msgs = calibrated_field(norm, cal, mag_finite)
    msgs += seg_msgs
    raw_gyro = gyro if gyro is not None else (None if rec is None else rec.gyro)
    down_norm = RowSizes.of(norm.down, norm.down_sizes).norms   # g; shared by the quasi-static share and the dip
    qs = np.abs(down_norm - 1.0) <= QUASI_STATIC_TOL_G
    qs_frac = float(np.mean(qs)) if len(qs) else float("nan")
    if cal is None and references is None:
        from .physical import offset_field_reason

        why = offset_field_reason(norm.down, norm.mag)
        if why:
            src = getattr(rec, "source", None)
            raise UserError(f"{src}: {why}" if src else why)
    if inclination_deg is not None and references is None:
        _site_dip_check(norm, mag, usable & qs, down_norm, inclination_deg, getattr(rec, "source", None))
    f_ref = cal.field_strength if cal is not None else None
    incl, incl_source = inclination_deg, "World Magnetic Model at --location"
    if incl is None and cal is not None:
        incl, incl_source = (cal.quality or {}).get("dip_deg"), "calibration"

    if fusion == "vqf" and raw_gyro is None:
        raise UserError(f"{getattr(rec, 'source', 'the data')}: --fusion vqf: the file has no gyro; give --gyro FILE or use --fusion off")
    no_vqf = fusion == "auto" and raw_gyro is not None and not fusion_available()
    if no_vqf:
        msgs.append("fusion: the data have a gyro, but the vqf package is not installed, so the heading is per "
                    "sample; pip install 'ecompass[fusion]' to fuse the gyro (--fusion vqf refuses without it)")
    if fusion != "off" and raw_gyro is not None and not no_vqf:
        from .recording import time_step_back

        back = time_step_back(norm.t)
        if back is not None:
            # The filter integrates the gyro from one row to the next: rows out of time order turn it wrongly.
            src = getattr(rec, "source", "the data")
            raise UserError(f"{src}: time goes back at data row {back + 1} ({norm.t[back - 1]:.4f} s, then "
                            f"{norm.t[back]:.4f} s): the gyro fusion needs the rows in time order; sort the file by "
                            "time, split it where two recordings were joined, or give --fusion off for the "
                            "per-sample heading")
        msgs += _repeated_times(norm.t, getattr(rec, "source", "the data"))
        imu_rows = getattr(rec, "imu", None)
        msgs += _gaps(norm.t, imu_rows.t if imu_rows is not None and imu_rows.gyro is not None else None)
        ts = _time_step(norm.t)
        amap = gyro_axes or norm.conventions.accel_axes
        pg = parse_axes(amap, "--gyro-axes")
        units = gyro_units or rec.conventions.get("gyro_units") or "auto"
        units_from = None if gyro_units else rec.conventions.get("gyro_units_from")
        fmt_units = rec.conventions.get("gyro_units")
        # The format's own unit (a log's rad/s), not a header's (which --gyro-units may override), nor a sidecar's.
        fmt_units = (fmt_units, rec.format) if fmt_units and gyro is None and \
            not rec.conventions.get("gyro_units_from") else None
        g_body, ginfo = resolve_gyro(norm.t, norm.down, mag, np.asarray(raw_gyro, float) @ pg.T,
                                     units=units, axes_map=amap, offset=gyro_offset,
                                     source=getattr(rec, "source", None), units_from=units_from,
                                     time_units=rec.info.get("time_units"), format_units=fmt_units,
                                     accel_axes=norm.conventions.accel_axes if gyro_axes else None, ts=ts)
        msgs += ginfo.messages
        imu = imu_body(rec, norm)
        if imu is not None:
            t_i, d_i, g_i = imu
            g_i = (g_i @ pg.T) * (np.pi / 180.0 if ginfo.units == "deg/s" else 1.0)
            if ginfo.offset_applied:
                from .gyro_conventions import shift

                g_i = shift(t_i, g_i, ginfo.offset_s)
            imu = (t_i, d_i, g_i)
        chk = None
        if cal is not None and apply_cal == "auto":
            chk = _gyro_checked_field(norm, cal, mag, usable, g_body, imu, ts, mag_finite)
            mag, usable = chk.mag, chk.usable
            msgs += chk.messages
            if chk.spans and not chk.applied_anywhere:
                # The recorded field is fused: the disturbance test takes its own strength and dip.
                f_ref = None
                if incl_source == "calibration":
                    incl = None
        res = fuse(norm.t, norm.down, mag, g_body, earth=earth, mode=mode, frame=norm.conventions.frame,
                   field_strength=f_ref, inclination_deg=incl, mag_usable=usable, imu=imu,
                   inclination_source=incl_source, time_step=ts)
        msgs += res.messages
        if cal is None:
            field_what = "magnetometer as recorded (no --cal)"
        elif chk is not None and chk.spans and not chk.applied_anywhere:
            field_what = "magnetometer as recorded (the calibration is not applied, see above)"
        elif chk is not None and not all(sp.applied for sp in chk.spans):
            field_what = "magnetometer calibrated where the gyro check kept the calibration"
        else:
            field_what = "calibrated magnetometer"
        msgs.append(f"heading: fused with VQF ({res.method}, gyro + accelerometer + {field_what}, "
                    f"{res.rate_hz:.0f} Hz); --fusion off gives the per-sample heading")
        msgs.append(_describe_disturbance(res.t, res.mag_disturbed, no_sample=~mag_finite,
                                          held=": the filter carries the heading on the gyro between readings")
                    + f" (|m| more than {100 * NORM_TOLERANCE:.0f} % from {res.field_ref_g:.3f} G "
                      f"({res.references['field']}), dip more than {DIP_TOLERANCE_DEG:.0f} deg from "
                      f"{res.inclination_ref_deg:.1f} deg ({res.references['inclination']}), or VQF's rejection: "
                      f"{100 * np.mean(res.vqf_disturbed):.1f} %)")
        flags = heading_flags(len(res.t), res.settling, ginfo.held)
        if flags is not None:
            msgs.append(_flags_note(res.t, flags))
        return HeadingRun(res.t, res.roll_deg, res.pitch_deg, res.heading_deg, res.q, res.mag_disturbed,
                          res.static_heading_deg, earth, res.method, res, ginfo, qs_frac, msgs, res.field_ref_g,
                          res.inclination_ref_deg, flags=flags)

    from .heading_rows import PerSampleRows

    # Without a calibration the field is the normalised one, whose norms the checks already took.
    m_sizes = RowSizes.of(mag, norm.mag_sizes if cal is None else None)
    norm_m = m_sizes.norms
    # The per-sample kernel and its refusals (field along gravity), on the segment-calibrated field:
    # per row, so computed here or block by block while the rows are written (rows_later).
    rows = PerSampleRows(norm.down, mag, usable, norm.conventions.frame, earth, down_norm, norm_m)
    dips = dip_of_rows_deg(norm.down, down_norm, mag)
    if references is not None:
        f0, i0 = references          # a later chunk: the first chunk's, so its own medians are not taken
    else:
        ok = usable & np.isfinite(norm_m)
        if f_ref:
            f0 = f_ref
        elif cal is None:
            # usable is row_finite(mag) there, and a finite norm has finite components: ok holds exactly
            # the finite norms, whose median the units checks took.
            f0 = m_sizes.median() if m_sizes.finite().size else np.nan
        else:
            f0 = median(norm_m[ok], overwrite=True) if ok.any() else np.nan
        i0 = incl if incl is not None else (median(dips[ok & qs], overwrite=True) if (ok & qs).any() else np.nan)
    with np.errstate(invalid="ignore"):
        dist = (np.abs(norm_m / f0 - 1.0) > NORM_TOLERANCE) | (np.abs(dips - i0) > DIP_TOLERANCE_DEG) | ~usable
    why = ("fusion off (--fusion off)" if fusion == "off" else "the vqf package is not installed" if no_vqf
           else "no gyro in the file")
    msgs.append(f"heading: per sample from the accelerometer and magnetometer ({why}); "
                f"{100 * (1 - qs_frac):.1f} % of samples are not quasi-static (|a| more than "
                f"{QUASI_STATIC_TOL_G} g from 1 g), so their tilt and heading are wrong"
                + ("; record the gyro and fuse it (--gyro FILE) for a heading that holds while moving"
                   if fusion != "off" and not no_vqf else ""))
    msgs.append(_describe_disturbance(norm.t, dist, no_sample=~mag_finite,
                                      held=": those rows have no per-sample heading"))
    if rows_later:
        return PerSampleRun(norm.t, dist, rows, earth, qs_frac, msgs, f0, i0)
    h, roll, pitch, q = rows.all()
    return HeadingRun(norm.t, roll, pitch, h, q, dist, h, earth, "per-sample", None, None, qs_frac, msgs, f0, i0)


@dataclass
class PerSampleRun:
    """The per-sample heading with its rows still to compute (``run_heading(..., rows_later=True)``).

    Every decision is taken (the refusals, the disturbance references and flags, the notes); the rows'
    heading, roll, pitch and quaternion come from ``rows`` block by block, the same numbers as
    :class:`HeadingRun` holds (:class:`ecompass.heading_rows.HeadingBlocks` lays them out as its columns).

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    mag_disturbed : numpy.ndarray of bool, shape (N,)
    rows : ecompass.heading_rows.PerSampleRows
    earth : str
    quasi_static_fraction : float
    messages : list of str
    field_ref_g, inclination_ref_deg : float
        The disturbance test's references (Gauss, degrees).
    """

    t: np.ndarray
    mag_disturbed: np.ndarray
    rows: object
    earth: str
    quasi_static_fraction: float
    messages: list
    field_ref_g: float
    inclination_ref_deg: float
    method: str = "per-sample"


#: Rows the site's dip check takes its median over, at most (evenly thinned).
SITE_DIP_ROWS = 20000


def _site_dip_check(norm, mag, ok, down_norm, inclination_deg, source):
    """Refuse a ``--location`` whose inclination the field's dip disagrees with (:func:`physical.site_dip_reason`)."""
    from .physical import site_dip_reason

    idx = np.flatnonzero(ok)
    idx = idx[::max(1, len(idx) // SITE_DIP_ROWS)]
    if not idx.size:
        return
    d = dip_deg(norm.down[idx] / down_norm[idx, None], mag[idx])
    d = d[np.isfinite(d)]
    why = site_dip_reason(median(d, overwrite=True) if d.size else np.nan, inclination_deg, int(d.size))
    if why:
        raise UserError(f"{source}: {why}" if source else why)


#: Share of rows repeating the time of the row before from which the fused heading is refused: the demo with
#: 5 % of its rows repeated is 8.9 deg RMS and 105 deg at worst off its own fused heading.
REPEATED_TIME_REFUSE = 0.01


def _repeated_times(t: np.ndarray, source: str) -> list:
    """Refuse times that repeat on more than a few rows; a note where a few do.

    The filter steps by the median interval on every row, so a row that repeats the time of the one
    before (a log written twice, a time column in coarse units) turns the gyro once more than the sensor
    turned.
    """
    from .recording import time_repeats

    n, first = time_repeats(t)
    if first is None:
        return []
    where = (f"{n} of {len(t)} rows repeat the time of the row before (the first: data row {first + 1}, "
             f"{t[first]:.4f} s)")
    why = "the filter steps by the median interval on every row, so each turns the gyro once more than the sensor did"
    if n > REPEATED_TIME_REFUSE * len(t):
        raise UserError(f"{source}: {where}: {why}; remove the repeated rows (a log written twice?), give the time "
                        "in finer units, or --fusion off for the per-sample heading")
    return [f"time: {where}; {why} (under {100 * REPEATED_TIME_REFUSE:.0f} % of the rows: the magnetometer "
            "corrects it)"]


def _time_step(t: np.ndarray) -> float | None:
    """The median time step of ``t`` (seconds) when every step is finite and the median positive: then
    it is what each of the gyro stage's parts (``median_step``, ``sample_time``, the gyro check) takes,
    and they take it from here; otherwise None, and each finds (or refuses) its own."""
    if len(t) < 2:
        return None
    dt = np.diff(t)
    if not np.isfinite(dt).all():
        return None
    ts = median(dt, overwrite=True)      # dt is this function's own
    return ts if ts > 0 else None


def _gaps(t: np.ndarray, t_imu: np.ndarray | None = None) -> list:
    """A note on gaps in time, naming the longest one's data row (the fused filter restarts after each:
    :func:`ecompass.fusion.gap_starts`, whose note gives the filter's side).

    With the IMU at its own rate (``t_imu``, seconds) the filter runs on the IMU's rows: a gap in the
    data (magnetometer) rows that they do not share is a magnetometer pause, with no restart, and is said
    so. A PX4 sample with 3 s of magnetometer messages left out was said to restart, and it did not.
    """
    from .recording import time_gaps

    n, at, longest = time_gaps(t)
    if not n:
        return []
    if t_imu is not None and len(t_imu) > 1:
        lo, hi = np.searchsorted(t_imu, [t[at - 1], t[at]])
        inside = t_imu[max(0, lo - 1):min(len(t_imu), hi + 1)]
        # The IMU's longest step across the data rows' longest gap: under half of it, the IMU went on.
        if inside.size < 2 or float(np.max(np.diff(inside))) < 0.5 * longest:
            return [f"time: {n} gap{'s' if n > 1 else ''} in the magnetometer's rows, the longest {longest:.1f} s "
                    f"before data row {at + 1} ({t[at]:.3f} s): the IMU rows go on across it, so the fused filter "
                    "turns with the gyro there and does not restart; the heading through it is the gyro's alone "
                    "(its drift is corrected when the magnetometer is back)"]
    return [f"time: {n} gap{'s' if n > 1 else ''} in the rows, the longest {longest:.1f} s before data row {at + 1} "
            f"({t[at]:.3f} s): no rows there, so a turn made in a gap is not integrated; the fused filter "
            "restarts after each gap (the fusion note) and takes the heading after it from the magnetometer "
            "afresh"]


def _gyro_checked_field(norm, cal, mag, usable, gyro, imu, ts=None, raw_finite=None):
    """The calibrated field, kept only in the spans where it agrees better with the gyro than the raw one
    (``ts``: :func:`_time_step` of ``norm.t``, or None; ``raw_finite``: ``row_finite(norm.mag)``)."""
    from .calibration_gyro_check import check_calibration_with_gyro, gyro_orientation
    from .segment_calibration import matches_source

    segs = getattr(cal, "segments", None)
    spans = None
    if segs and matches_source(segs, norm.t):
        spans = [(s["t_start"], s["t_end"], f"segment {s['segment']} (state {s['state']})")
                 for s in segs["spans"] if s["calibrated"]]
    q6 = gyro_orientation(norm.t, norm.down, gyro, imu, ts=ts)
    return check_calibration_with_gyro(norm.t, q6, norm.mag, mag, usable, spans, ts=ts, raw_finite=raw_finite)


def heading_of_file(path: str, cal=None, cal_path: str | None = None, gyro_path: str | None = None,
                    fusion: str = "auto", earth: str = "ned", mode: str = "offline", gyro_units: str | None = None,
                    gyro_axes: str | None = None, gyro_offset="auto", inclination_deg: float | None = None,
                    options: dict | None = None, say=None, apply_cal: str = "auto"):
    """``ecompass heading`` on a whole file (the fused path): read, check the calibration, fuse.

    The command line and ``bench/fusion.py`` both call this, so a script gets
    the CLI's numbers.

    Parameters
    ----------
    path : str
        Data file.
    cal : ecompass.calfile.Calibration, optional
    cal_path : str, optional
        The calibration's file name, for messages.
    gyro_path : str, optional
        ``--gyro FILE``: a gyro table with the same rows as ``path``.
    fusion, earth, mode, gyro_units, gyro_axes, gyro_offset, inclination_deg, apply_cal
        As for :func:`run_heading` (``gyro_offset`` in seconds, ``auto`` or ``off``).
    options : dict, optional
        Convention and reader options, as for :func:`ecompass.pipeline.load_normalised`.
    say : callable, optional
        Takes each note and warning line as it is found (``note: ...``, ``warning: ...``).

    Returns
    -------
    run : HeadingRun
    norm : ecompass.normalise.Normalised
    lines : list of str
        Every note and warning line, in order (also given to ``say``).
    """
    from . import pipeline

    lines = []

    def tell(line):
        lines.append(line)
        if say is not None:
            say(line)

    options = options or {}
    if cal is None:
        norm, rec = pipeline.load_normalised(path, inclination_deg=inclination_deg, **options)
        notes, warnings = [], []
    else:
        norm, rec, cal, notes = pipeline.load_for_heading(path, cal, cal_path or "the calibration",
                                                          inclination_deg=inclination_deg, **options)
        warnings = pipeline.check_calibration(norm, cal, path, cal_path or "the calibration",
                                              inclination_deg=inclination_deg)
    for m in norm.messages + notes:
        tell("note: " + m)
    # The normalisation's own (a reflecting axis map, the hemisphere assumed, the units) come first.
    for w in norm.warnings + warnings:
        tell("warning: " + w)
    gyro = pipeline.sidecar_gyro(rec, gyro_path, fusion, tell)
    run = run_heading(norm, rec, cal, fusion=fusion, earth=earth, mode=mode, gyro=gyro, gyro_units=gyro_units,
                      gyro_axes=gyro_axes, gyro_offset=pipeline.parse_gyro_offset(gyro_offset),
                      inclination_deg=inclination_deg, apply_cal=apply_cal)
    for m in run.messages:
        tell("note: " + m)
    run.time_name = pipeline.time_column(rec)
    return run, norm, lines
