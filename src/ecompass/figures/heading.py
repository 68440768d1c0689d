"""The figures of a heading run, each with its one-line caption.

Heading, roll and pitch over time (fused and per-sample when the run fused a
gyro), the spans where the magnetometer was flagged as disturbed, the spans
of a fused run's ``heading_flags`` rows (:mod:`ecompass.heading_run`), and, with
a reference, the error over time and its histogram under the same gating as
:mod:`ecompass.evaluate` (quasi-static samples, body +x within
:data:`MAX_X_ELEVATION_DEG` of level).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..evaluate import heading_error, quasi_static, wrap180
from ..fusion import ONLINE_SETTLE_S, span_list
from ..heading_run import FLAG_GYRO_HELD, FLAG_SETTLING
from . import data as fd
from .model import Figure, Panel, Trace

#: Compare only where +x is within this of level (as the demo): heading of +x is ill-defined near vertical.
MAX_X_ELEVATION_DEG = 40.0
MAX_POINTS = 20000
DISTURBED_COLOUR = "#ff7f0e"
REFERENCE_COLOUR = "#2ca02c"
#: The ``heading_flags`` bits drawn as bands: (bit, colour, its name in the caption, short name (legend:
#: "heading_flags BIT: NAME"), what the bit means in the notes).
FLAG_BANDS = (
    (FLAG_SETTLING, "#9467bd", "purple", "filter settling",
     f"the online filter still settling (first {ONLINE_SETTLE_S:.0f} s after its start or a restart after a "
     "time gap)"),
    (FLAG_GYRO_HELD, "#17becf", "cyan", "gyro held",
     "no gyro reading of its own (the gyro table's end reading held after an applied --gyro-offset)"),
)


def x_elevation_deg(down: np.ndarray) -> np.ndarray:
    """Elevation of body +x above the horizontal, degrees, from the gravity direction (g, body axes)."""
    d = np.asarray(down, float)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = d[:, 0] / np.linalg.norm(d, axis=1)
    return np.degrees(np.arcsin(np.clip(-u, -1.0, 1.0)))


def comparison_gate(down: np.ndarray, gyro: np.ndarray | None) -> np.ndarray:
    """Samples where a heading is compared with a reference: quasi-static and +x near level."""
    with np.errstate(invalid="ignore"):
        return quasi_static(down, gyro) & (np.abs(x_elevation_deg(down)) < MAX_X_ELEVATION_DEG)


@dataclass
class HeadingView:
    """Everything the heading figures draw.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    heading_deg, roll_deg, pitch_deg : numpy.ndarray, shape (N,)
        The run's output, degrees (fused when ``method`` is not ``per-sample``).
    method : str
        ``per-sample`` or the fusion method (``vqf-offline`` ...).
    per_sample_heading_deg : numpy.ndarray or None
        The per-sample (accelerometer + magnetometer) heading, when the output is fused.
    disturbed : numpy.ndarray of bool or None
        Samples whose magnetometer was flagged as disturbed.
    disturbed_how : str
        How the flags were made (said in the caption).
    reference_deg : numpy.ndarray or None
        Reference heading on the same rows, degrees.
    reference_source : str
    gate : numpy.ndarray of bool
        Rows compared with the reference (:func:`comparison_gate`).
    source : str
    flags : numpy.ndarray of uint8 or None
        A fused run's ``heading_flags`` bits (:data:`FLAG_BANDS`); None when no row has one.
    """

    t: np.ndarray
    heading_deg: np.ndarray
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    method: str = "per-sample"
    per_sample_heading_deg: np.ndarray | None = None
    disturbed: np.ndarray | None = None
    disturbed_how: str = ""
    reference_deg: np.ndarray | None = None
    reference_source: str = ""
    gate: np.ndarray | None = None
    source: str = ""
    flags: np.ndarray | None = None


def from_result(res, norm, cal=None, reference=None, source: str = "") -> HeadingView:
    """The view of a heading result (:class:`ecompass.pipeline.HeadingResult` or a fused run).

    A fused run carries ``static_heading_deg`` (per-sample heading),
    ``mag_disturbed`` and ``flags`` (``heading_flags``, when a row has a
    bit); without the first two, and with a calibration, samples are flagged
    as disturbed by the calibration's own rejection test on ``|m_cal|``.

    Parameters
    ----------
    res : object
        With ``t, heading_deg, roll_deg, pitch_deg`` (degrees).
    norm : ecompass.normalise.Normalised
    cal : ecompass.calfile.Calibration, optional
    reference : ecompass.reference.Reference, optional
    """
    method = getattr(res, "method", "per-sample")
    per = getattr(res, "static_heading_deg", None)
    dist = getattr(res, "mag_disturbed", None)
    flags = getattr(res, "flags", None)
    how = "flagged by the fusion (|m| and dip against the reference field, and the filter's own test)"
    if dist is None and cal is not None:
        from .calibration import _rejected_by_field

        dist = np.zeros(len(res.t), bool)
        ok = np.all(np.isfinite(norm.mag), axis=1)
        dist[ok] = _rejected_by_field(cal, norm.mag[ok]) if ok.any() else False
        how = "|m_cal| off its median by more than the calibration's rejection threshold"
    elif dist is None:
        how = "no calibration given: no disturbance flags"
    return HeadingView(np.asarray(res.t, float), np.asarray(res.heading_deg, float), np.asarray(res.roll_deg, float),
                       np.asarray(res.pitch_deg, float), method,
                       None if per is None or method == "per-sample" else np.asarray(per, float),
                       None if dist is None else np.asarray(dist, bool), how,
                       None if reference is None else reference.heading_deg,
                       "" if reference is None else reference.source,
                       comparison_gate(norm.down, norm.gyro), source,
                       None if flags is None else np.asarray(flags, np.uint8))


def _idx(n: int) -> np.ndarray:
    return fd.thin(np.arange(n), MAX_POINTS)


def _disturbed_spans(v: HeadingView, p: Panel) -> int:
    if v.disturbed is None:
        return 0
    sp = fd.spans(v.t, v.disturbed)
    for a, b in sp[:500]:
        p.spans.append((a, b, DISTURBED_COLOUR, "magnetometer disturbed"))
    return len(sp)


def _flag_spans(v: HeadingView, p: Panel) -> list:
    """Bands of the ``heading_flags`` rows, one colour per bit; returns the notes' lines (none without flags)."""
    if v.flags is None:
        return []
    notes = []
    for bit, colour, _, short, what in FLAG_BANDS:
        on = (v.flags & bit) != 0
        k = int(np.count_nonzero(on))
        if not k:
            continue
        sp = fd.spans(v.t, on)
        for a, b in sp[:500]:
            p.spans.append((a, b, colour, f"heading_flags {bit}: {short}"))
        notes.append(f"heading_flags {bit}: {k} rows, {100 * k / len(v.flags):.1f} % of the samples, "
                     f"{len(sp)} span{'' if len(sp) == 1 else 's'} ({span_list(sp)}): {what}")
    return notes


def _flags_caption(v: HeadingView) -> str:
    """The caption's words for the bands drawn by :func:`_flag_spans` ("" without flags)."""
    if v.flags is None:
        return ""
    drawn = [f"{name} bands mark heading_flags {bit} ({short})" for bit, _, name, short, _ in FLAG_BANDS
             if np.any(v.flags & bit)]
    text = "; ".join(drawn)
    return f" {text[:1].upper()}{text[1:]}: rows whose fused heading may be less right than the rest."


def heading_figure(v: HeadingView) -> Figure:
    """Heading over time (fused and per-sample), reference, disturbed spans."""
    i = _idx(len(v.t))
    fused = v.method != "per-sample"
    tr = []
    if v.per_sample_heading_deg is not None:
        tr.append(Trace("points", "per-sample (accelerometer + magnetometer)", "#9e9e9e", v.t[i],
                        v.per_sample_heading_deg[i], size=2))
    tr.append(Trace("points", f"heading ({v.method})", "#1f77b4", v.t[i], v.heading_deg[i], size=2))
    if v.reference_deg is not None:
        tr.append(Trace("points", "reference", REFERENCE_COLOUR, v.t[i], v.reference_deg[i], size=1.5))
    p = Panel("2d", "", xlabel="t (s)", ylabel="heading (deg, clockwise from magnetic north)", traces=tr,
              yrange=(0, 360))
    n = _disturbed_spans(v, p)
    notes = [f"disturbed: {n} spans, {100 * float(np.mean(v.disturbed)):.1f} % of the samples ({v.disturbed_how})"
             if v.disturbed is not None else f"disturbed: {v.disturbed_how}"]
    notes += _flag_spans(v, p)
    return Figure("heading", "Heading over time",
                  ("Fused heading in blue, the per-sample compass in grey: " if fused else
                   "Per-sample compass heading (no gyro fusion): ")
                  + "orange bands are spans where the magnetometer was flagged as disturbed; headings there are "
                    "suspect." + _flags_caption(v), [p], notes=notes)


def attitude_figure(v: HeadingView) -> Figure:
    """Roll and pitch over time."""
    i = _idx(len(v.t))
    p = Panel("2d", "", xlabel="t (s)", ylabel="angle (deg)",
              traces=[Trace("line", "roll", "#1f77b4", v.t[i], v.roll_deg[i], size=1),
                      Trace("line", "pitch", "#d62728", v.t[i], v.pitch_deg[i], size=1)])
    _disturbed_spans(v, p)
    return Figure("attitude", "Roll and pitch over time",
                  "Tilt from the " + ("fused orientation" if v.method != "per-sample" else
                                      "accelerometer alone: wrong wherever the sensor accelerates")
                  + "; a heading at large tilt is more sensitive to calibration errors.", [p])


def error_figure(v: HeadingView) -> Figure | None:
    """Error against the reference over time and its histogram, on the gated samples."""
    if v.reference_deg is None:
        return None
    e = wrap180(v.heading_deg - v.reference_deg)
    gate = v.gate & np.isfinite(e)
    stats = heading_error(v.heading_deg, v.reference_deg, v.gate)
    i = _idx(len(v.t))
    gi, oi = i[gate[i]], i[~gate[i] & np.isfinite(e[i])]
    ts = Panel("2d", "over time", xlabel="t (s)", ylabel="heading - reference (deg)",
               traces=[Trace("points", "not compared (moving or +x steep)", "#c7c7c7", v.t[oi], e[oi], size=1.5),
                       Trace("points", "compared", "#1f77b4", v.t[gi], e[gi], size=2)],
               hlines=[(stats.offset, "#000000", "constant offset")] if stats.n else [])
    _disturbed_spans(v, ts)
    _flag_spans(v, ts)
    lo, hi = (np.percentile(e[gate], [0.5, 99.5]) if gate.any() else (-10, 10))
    c, n, w = fd.histogram(e[gate], 60, (min(lo, -1), max(hi, 1)))
    hist = Panel("2d", "histogram (compared samples)", xlabel="heading - reference (deg)", ylabel="samples",
                 traces=[Trace("bars", "compared", "#1f77b4", c, n, extra={"width": w})])
    notes = [f"reference: {v.reference_source}", stats.line() if stats.n else "no sample passes the gate"]
    if v.per_sample_heading_deg is not None:
        ps = heading_error(v.per_sample_heading_deg, v.reference_deg, v.gate)
        notes.append("per-sample heading: " + (ps.line() if ps.n else "no sample"))
    for bit, _, _, short, _ in FLAG_BANDS if v.flags is not None and stats.n else ():
        # How much less right the flagged rows are: against the whole run's offset, not one of their own.
        on = gate & ((v.flags & bit) != 0)
        if on.any():
            rms = float(np.sqrt(np.mean(wrap180(e[on] - stats.offset) ** 2)))
            notes.append(f"heading_flags {bit} ({short}): {int(on.sum())} compared samples, RMS {rms:.2f} deg "
                         "after removing the constant offset of all compared samples")
    return Figure("error", "Error against the reference",
                  f"Compared only where the accelerometer measures gravity alone and +x is within "
                  f"{MAX_X_ELEVATION_DEG:.0f} deg of level (as ecompass.evaluate gates); a constant offset is "
                  "the reference's own north." + _flags_caption(v), [ts, hist], notes=notes)


def heading_figures(v: HeadingView) -> list:
    """Every figure of the heading report, in reading order."""
    figs = [heading_figure(v), attitude_figure(v)]
    err = error_figure(v)
    return figs + ([err] if err is not None else [])
