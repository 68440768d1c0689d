"""A calibration per distortion segment: fit each, apply each to its own time span.

A magnet attached mid-recording, a payload switched on: the hard iron
changes at a step (:mod:`ecompass.segments` finds the steps). The main
calibration is fitted on one distortion state; here every other state is
fitted on its own samples, with the Earth's field strength of the main fit
as a prior (the field itself did not change, the sensor's distortion did).
The calibration file keeps them as ``segments``: time spans, each with its
offset and matrix, or ``calibrated: false`` and the reason.

Applying: each sample gets the calibration of the span it lies in. A sample
in no calibrated span (a transition between segments, or a segment that
could not be calibrated) is marked unusable: the fusion flags it disturbed
and its filter rejects it. Spans are times in the calibrated recording, so
they are applied only to that recording (same rows and duration); another
file gets the main calibration, with a note.
"""
from __future__ import annotations

import numpy as np

from .apply import apply_calibration
from .rows import row_finite


def fit_segments(norm, idx, segs, chosen, main, model: str = "auto") -> dict | None:
    """Per-segment calibrations for a log with step changes (``None`` without steps).

    Parameters
    ----------
    norm : ecompass.normalise.Normalised
    idx : numpy.ndarray
        Rows of ``norm`` the segments index into.
    segs : list of ecompass.segments.Segment
    chosen : list of Segment
        The segments the main calibration was fitted on.
    main : ecompass.fit.FitResult
        The main fit (its field strength is the prior).
    model : str
        Model asked for the main fit.

    Returns
    -------
    dict
        ``{"source_rows", "source_duration_s", "spans": [...]}``; each span has
        ``segment, t_start, t_end, state, calibrated`` and either ``offset``
        (Gauss), ``matrix``, ``model``, ``residual_pct``, ``samples`` or ``reason``.
    """
    from .fit import CalibrationRefused, fit_calibration

    if len(segs) < 2:
        return None
    fits = {}
    for state in sorted({sg.state for sg in segs}):
        members = [sg for sg in segs if sg.state == state]
        if any(sg in chosen for sg in members):
            fits[state] = ("main", main)
            continue
        rows = idx[np.concatenate([np.arange(sg.start, sg.stop) for sg in members])]
        try:
            res = fit_calibration(norm.down[rows], norm.mag[rows], model=model, field_strength=main.field_strength,
                                  align="off", assess=False)
            fits[state] = ("own", res)
        except (CalibrationRefused, np.linalg.LinAlgError) as e:
            reason = "; ".join(getattr(e, "reasons", []) or [str(e)])
            fits[state] = ("refused", reason)
    spans = []
    for i, sg in enumerate(segs):
        kind, res = fits[sg.state]
        span = {"segment": i + 1, "t_start": float(sg.t_start), "t_end": float(sg.t_end),
                "state": "ABCDEFGH"[sg.state], "calibrated": kind != "refused"}
        if kind == "refused":
            span["reason"] = res
        else:
            span.update(offset=[float(x) for x in res.offset], matrix=[[float(x) for x in r] for r in res.matrix],
                        model=res.model, residual_pct=float(res.residual_pct), samples=int(res.samples),
                        fitted_on="the main calibration's segments" if kind == "main" else "this state's segments")
        spans.append(span)
    t = norm.t
    return {"source_rows": int(len(t)), "source_duration_s": float(t[-1] - t[0]) if len(t) else 0.0,
            "spans": spans}


def describe(segments: dict) -> list:
    """One line per span for reports."""
    out = []
    for s in segments["spans"]:
        head = f"segment {s['segment']} ({s['t_start']:.1f}-{s['t_end']:.1f} s, state {s['state']}): "
        if s["calibrated"]:
            out.append(head + f"model {s['model']}, offset [" + ", ".join(f"{x:+.4f}" for x in s["offset"])
                       + f"] G, residual {s['residual_pct']:.2f} %, fitted on {s['fitted_on']}")
        else:
            out.append(head + "not calibrated (" + s["reason"] + "); its samples are flagged and rejected")
    return out


def matches_source(segments: dict, t: np.ndarray) -> bool:
    """Whether ``t`` (seconds) is the recording the segments were fitted on (same rows and duration)."""
    if not len(t):
        return False
    step = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return (int(segments.get("source_rows", -1)) == len(t)
            and abs(float(segments.get("source_duration_s", -1)) - float(t[-1] - t[0])) <= max(step, 1e-6))


def calibrated_field(norm, cal, finite=None):
    """The calibrated field and where it is usable.

    Parameters
    ----------
    norm : ecompass.normalise.Normalised
    cal : ecompass.calfile.Calibration or None
    finite : numpy.ndarray of bool, shape (N,), optional
        ``row_finite(norm.mag)``, when the caller has it.

    Returns
    -------
    mag : numpy.ndarray, shape (N, 3)
        Gauss, body axes: calibrated where usable, the raw field elsewhere.
    usable : numpy.ndarray of bool, shape (N,)
    messages : list of str
    """
    finite = row_finite(norm.mag) if finite is None else finite
    if cal is None:
        return norm.mag, finite, []
    mag = apply_calibration(norm.mag, cal.offset, cal.matrix)
    segs = getattr(cal, "segments", None)
    if not segs:
        return mag, finite, []
    if not matches_source(segs, norm.t):
        return mag, finite, [f"the calibration carries {len(segs['spans'])} segment calibrations for the recording "
                             f"it was fitted on ({segs['source_rows']} rows, {segs['source_duration_s']:.1f} s); "
                             f"this file differs ({len(norm.t)} rows), so the main calibration is applied throughout"]
    usable = np.zeros(len(norm.t), bool)
    out = np.array(norm.mag, float)
    for s in segs["spans"]:
        inside = (norm.t >= s["t_start"]) & (norm.t <= s["t_end"])
        if s["calibrated"]:
            out[inside] = apply_calibration(norm.mag[inside], np.asarray(s["offset"]), np.asarray(s["matrix"]))
            usable |= inside
    usable &= finite
    msgs = ["segments: each distortion segment calibrated on its own time span: " + "; ".join(describe(segs))]
    rest = ~usable & finite
    if rest.any():
        msgs.append(f"segments: {100 * rest.mean():.1f} % of samples lie in no calibrated segment (transitions or "
                    "uncalibratable segments): flagged disturbed, their field is not trusted")
    return out, usable, msgs
