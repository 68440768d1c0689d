"""The figures of a calibration, each with its one-line caption.

Build a :class:`CalibrationView` from a fresh run (:func:`from_run`) or from
an existing calibration file and the data (:func:`from_calibration`), then
:func:`calibration_figures` lists the figures.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..apply import apply_calibration
from ..quality import dip_angles_deg
from . import data as fd
from .model import Figure, Panel, Trace

#: Most points drawn per 3-D panel and per time series.
MAX_SPHERE_POINTS = 6000
MAX_SERIES_POINTS = 20000


@dataclass
class CalibrationView:
    """Everything the calibration figures draw.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    mag : numpy.ndarray, shape (N, 3)
        Raw field, body axes, Gauss.
    calibration : ecompass.calfile.Calibration
    classes : ecompass.figures.data.SampleClasses
    segments : list of dict
        The calibration's ``quality["segments"]`` (``t_start``, ``t_end``, ...).
    static : numpy.ndarray of bool, shape (N,)
        Quasi-static rows (the dip angle is read from them).
    fit : ecompass.fit.geometric.GeometricFit or None
        The fit, when the calibration was made in this run (heading error against tilt).
    inclination_deg : float or None
        Expected inclination at the site (World Magnetic Model or ``--inclination``), degrees.
    source : str
        Data file.
    rejection : str
        How the rejected samples were found (said in the caption).
    """

    t: np.ndarray
    down: np.ndarray
    mag: np.ndarray
    calibration: object
    classes: fd.SampleClasses
    segments: list
    static: np.ndarray
    fit: object = None
    inclination_deg: float | None = None
    source: str = ""
    rejection: str = ""
    mag_cal: np.ndarray = field(init=False)

    def __post_init__(self):
        c = self.calibration
        self.mag_cal = apply_calibration(self.mag, c.offset, c.matrix)


def _rejected_by_fit(fit, mag_rows: np.ndarray) -> np.ndarray:
    """The fit's own rejection test on its rows: |r1| >= REJECT_SIGMA * sigma1 (as ``fit_calibration`` counts)."""
    from ..fit.geometric import Problem, residual_parts
    from ..fit.robust import REJECT_SIGMA

    r1 = residual_parts(fit.p, fit.spec, Problem(mag_rows, mag_rows, np.zeros(len(mag_rows), bool)))[0]
    return ~(np.abs(r1) < REJECT_SIGMA * fit.sigma1)


def _rejected_by_field(cal, mag_rows: np.ndarray) -> np.ndarray:
    """Rejection without the fit: |m_cal| off its median by more than 4.5 times the recorded field noise."""
    from ..fit.robust import REJECT_SIGMA

    n = fd.magnitude(apply_calibration(mag_rows, cal.offset, cal.matrix))
    rel = n / np.median(n) - 1.0
    sig = (cal.extra or {}).get("sigma_field_rel")
    if not sig:
        from ..fit.robust import mad_sigma
        sig = mad_sigma(rel)
    return np.abs(rel) >= REJECT_SIGMA * float(sig)


def from_run(run, inclination_deg: float | None = None, source: str = "") -> CalibrationView:
    """The view of a calibration made in this run (:class:`ecompass.pipeline.CalibrationRun`)."""
    from ..fit import valid_rows
    from ..fit.static import static_mask

    norm = run.normalised
    ok = valid_rows(norm.down, norm.mag)
    rows = np.asarray(run.rows, int)
    fit = getattr(run.fit, "fit", None)
    if fit is not None:
        rej = _rejected_by_fit(fit, norm.mag[rows])
        how = f"|m| beyond {_reject_sigma()} robust standard deviations of the fit (the fit's own test)"
    elif not (run.calibration.quality or {}).get("rejected"):
        rej = np.zeros(len(rows), bool)
        how = "none (this model rejects no samples)"
    else:
        rej = _rejected_by_field(run.calibration, norm.mag[rows])
        how = f"|m_cal| beyond {_reject_sigma()} times the field noise from its median"
    classes = fd.classify(len(norm.t), ok, [(s.start, s.stop) for s in run.segments], rows, rows[rej])
    static = np.zeros(len(norm.t), bool)
    static[ok] = static_mask(norm.down[ok], None if norm.gyro is None else norm.gyro[ok])
    return CalibrationView(norm.t, norm.down, norm.mag, run.calibration, classes,
                           list((run.calibration.quality or {}).get("segments", [])), static, fit,
                           inclination_deg, source, how)


def _reject_sigma():
    from ..fit.robust import REJECT_SIGMA
    return f"{REJECT_SIGMA:g}"


def from_calibration(cal, norm, inclination_deg: float | None = None, source: str = "") -> CalibrationView:
    """The view of an existing calibration on a data file (``ecompass report CAL.json FILE``).

    The segments recorded in the calibration are matched to the file by
    time; samples inside the segment used are "calibrated on". The fit
    itself is not repeated: rejected samples are found by the fit's own test
    with the parameters the file stores, or, in an older file without them,
    from ``|m_cal|`` and the recorded field noise (the notes say which).
    """
    from ..fit import valid_rows
    from ..fit.static import static_mask

    ok = valid_rows(norm.down, norm.mag)
    idx = np.flatnonzero(ok)
    q = cal.quality or {}
    segs = list(q.get("segments", []))
    t = norm.t[idx]
    bounds = []
    for s in segs:
        a = int(np.searchsorted(t, s["t_start"], side="left"))
        b = int(np.searchsorted(t, s["t_end"], side="right"))
        bounds.append((a, b))
    used_k = q.get("segment_used") or 1
    if segs:
        a, b = bounds[used_k - 1]
        state = segs[used_k - 1].get("state")
        rows = np.concatenate([idx[a2:b2] for (a2, b2), s in zip(bounds, segs) if s.get("state") == state]
                              or [idx[a:b]])
    else:
        rows = idx
    from ..fit.uncertainty import fit_from_stored

    stored = fit_from_stored((cal.extra or {}).get("fit_parameters"))
    if not q.get("rejected"):
        rej, how = np.zeros(len(rows), bool), "none (the calibration rejected no samples)"
    elif stored is not None and stored.sigma1 is not None:
        # The fit's own test, with the parameters and noise the file stores (not refitted).
        rej = _rejected_by_fit(stored, norm.mag[rows])
        how = (f"|m| beyond {_reject_sigma()} robust standard deviations of the fit (the fit's own test, from the "
               "parameters stored in the calibration file)")
    else:
        rej = _rejected_by_field(cal, norm.mag[rows])
        how = (f"|m_cal| beyond {_reject_sigma()} times the recorded field noise from its median (the fit is "
               "not repeated, and this older file does not store its parameters)")
    classes = fd.classify(len(norm.t), ok, bounds, rows, rows[rej])
    static = np.zeros(len(norm.t), bool)
    static[ok] = static_mask(norm.down[ok], None if norm.gyro is None else norm.gyro[ok])
    return CalibrationView(norm.t, norm.down, norm.mag, cal, classes, segs, static, None, inclination_deg,
                           source, how)


# ---------------------------------------------------------------- figures


def sphere_figure(v: CalibrationView) -> Figure:
    """Field points before and after on the sphere, by class, with the fitted ellipsoid."""
    cal = v.calibration
    groups = fd.point_groups(v.classes)
    total = sum(g.index.size for g in groups)
    before, after = [], []
    for g in groups:
        sel = fd.thin(g.index, max(1, int(MAX_SPHERE_POINTS * g.index.size / max(total, 1))))
        if g.key == fd.REJECTED:
            sel = g.index if g.index.size <= MAX_SPHERE_POINTS // 4 else fd.thin(g.index, MAX_SPHERE_POINTS // 4)
        m, c = v.mag[sel], v.mag_cal[sel]
        before.append(Trace("points", g.label, g.colour, m[:, 0], m[:, 1], m[:, 2], size=2))
        after.append(Trace("points", g.label, g.colour, c[:, 0], c[:, 1], c[:, 2], size=2))
    ex, ey, ez = fd.ellipsoid_mesh(cal.offset, cal.matrix, cal.field_strength, 18)
    sx, sy, sz = fd.sphere_mesh(cal.field_strength, 18)
    before.append(Trace("surface", "fitted ellipsoid", fd.FIT_COLOUR, ex, ey, ez, opacity=0.08))
    after.append(Trace("surface", f"sphere |m| = {cal.field_strength:.3f} G", fd.FIT_COLOUR, sx, sy, sz,
                       opacity=0.08))
    lab = dict(xlabel="x (G)", ylabel="y (G)", zlabel="z (G)", equal=True)
    return Figure("sphere", "Field points before and after calibration",
                  "Before: the raw points should lie on the grey ellipsoid; after: on the sphere, evenly "
                  "spread over it. Red points were rejected as disturbed"
                  + ("; each segment has its own colour." if len(v.segments) > 1 else "."),
                  [Panel("3d", "before (raw)", traces=before, **lab), Panel("3d", "after (calibrated)",
                                                                            traces=after, **lab)],
                  notes=[f"{g.label}: {g.index.size} samples" for g in groups] + [f"rejected: {v.rejection}"]
                  + ([f"drawn: {before_n} of {total} samples, evenly spaced in time"]
                     if (before_n := sum(t.count() for t in before)) < total else []))


def coverage_figure(v: CalibrationView) -> Figure:
    """The equal-area coverage map of the calibrated field directions, each empty region numbered.

    The rows are the calibration's own (every sample calibrated on, as the
    text report's coverage counts them) and the motions come from
    :func:`ecompass.motion_needed.motions_for_field` at the fitted dip, so the
    key says what the text report's "motion still needed" lines say.
    """
    from ..motion_needed import motions_for_field

    cal = v.calibration
    q = cal.quality or {}
    mag = v.mag_cal[v.classes.used]
    frame = getattr(cal.conventions, "frame", None) or "z-down"
    motions = motions_for_field(mag, q.get("dip_deg"), frame)
    fig = coverage_map(fd.coverage_cells(mag), "calibrated field directions of the samples calibrated on", motions,
                       three_d=cal.model not in ("2d", "note-2d"))
    hints = [r["text"] for r in q.get("reasons", []) if r.get("code") in ("coverage", "uncertain")]
    fig.notes = ["warning: " + h for h in hints] + fig.notes
    return fig


def coverage_map(cells, what: str, motions=None, three_d: bool = True) -> Figure:
    """An equal-area (Lambert cylindrical) map of coverage cells: longitude against z of the direction.

    Shared with the live view: ``cells`` from :func:`ecompass.figures.data.coverage_cells`.

    Parameters
    ----------
    cells : list of ecompass.figures.data.CoverageCell
    what : str
        What the directions are (the panel's title).
    motions : list of ecompass.motion_needed.MotionNeeded, optional
        The empty regions and their motions: each region is numbered on the map and listed in the key.
    three_d : bool
        False for a 2-D calibration (the key says the motions are for a 3-D one).
    """
    from ..motion_needed import cell_centres, report_lines

    counts = np.array([c.count for c in cells], float)
    empty = np.array([c.empty for c in cells])
    tr = Trace("cells", "samples per region", "#1f77b4",
               extra=dict(x0=np.array([c.lon0 for c in cells]), x1=np.array([c.lon1 for c in cells]),
                          y0=np.array([c.z0 for c in cells]), y1=np.array([c.z1 for c in cells]),
                          values=counts, empty=empty,
                          text=[f"region {c.index}: {c.count} samples" for c in cells]))
    traces = [tr]
    key = []
    if motions is not None:
        key = report_lines([m.to_dict() for m in motions], three_d, listed=None)
        by_index = {c.index: c for c in cells}
        xs, ys = [], []
        for m in motions:
            # the label sits on the region's cell nearest its centre direction
            c = by_index[int(m.cells[np.argmax(cell_centres()[m.cells] @ m.centre)])]
            xs.append(0.5 * (c.lon0 + c.lon1))
            ys.append(0.5 * (c.z0 + c.z1))
        if motions:
            traces.append(Trace("labels", "", "#000000", np.array(xs), np.array(ys),
                                extra=dict(text=[str(m.number) for m in motions],
                                           hover=[m.label() for m in motions])))
    n_empty = int(empty.sum())
    return Figure("coverage", "Coverage of the sphere of field directions",
                  "Each cell is 1 % of the sphere (equal area); pink cells (marked x) were never visited"
                  + ("; each numbered empty region is listed with the motion that fills it."
                     if motions else ": turn the sensor so the field points there."),
                  [Panel("map", what, xlabel="longitude of the field direction (deg, from +x towards +y)",
                         ylabel="z of the unit field direction", traces=traces)],
                  notes=[f"{100 - n_empty} of 100 regions visited, {n_empty} empty"
                         + (f" in {len(motions)} connected region{'s' if len(motions) != 1 else ''}"
                            if motions else "")],
                  key=key)


def magnitude_figure(v: CalibrationView) -> Figure:
    """|m| over time, before and after, with rejected spans and segment boundaries."""
    ok = v.classes.usable
    sel = fd.thin(np.flatnonzero(ok), MAX_SERIES_POINTS)
    t = v.t[sel]
    raw, cal = fd.magnitude(v.mag[sel]), fd.magnitude(v.mag_cal[sel])
    p = Panel("2d", "", xlabel="t (s)", ylabel="|m| (G)",
              traces=[Trace("line", "before (raw)", "#7f7f7f", t, raw, size=1),
                      Trace("line", "after (calibrated)", "#1f77b4", t, cal, size=1)],
              hlines=[(v.calibration.field_strength, fd.FIT_COLOUR, "fitted field strength")])
    for a, b in fd.spans(v.t, v.classes.rejected)[:500]:
        p.spans.append((a, b, fd.REJECTED_COLOUR, "rejected"))
    for x in fd.segment_boundaries(v.segments):
        p.vlines.append((x, "#000000", "segment boundary"))
    return Figure("magnitude", "Field magnitude over time",
                  "After calibration |m| should be flat at the field strength; red bands are rejected "
                  "(disturbed) samples, black lines segment boundaries where the distortion changed.", [p])


def dip_figure(v: CalibrationView) -> Figure:
    """Dip angle over time and its histogram, against the expected inclination when known."""
    ok = v.classes.usable & v.static
    sel = fd.thin(np.flatnonzero(ok), MAX_SERIES_POINTS)
    dip_b = dip_angles_deg(v.down[sel], v.mag[sel])
    dip_a = dip_angles_deg(v.down[sel], v.mag_cal[sel])
    ts = Panel("2d", "over time (quasi-static samples)", xlabel="t (s)", ylabel="dip (deg)",
               traces=[Trace("points", "before", "#7f7f7f", v.t[sel], dip_b, size=2),
                       Trace("points", "after", "#1f77b4", v.t[sel], dip_a, size=2)])
    for x in fd.segment_boundaries(v.segments):
        ts.vlines.append((x, "#000000", "segment boundary"))
    lo, hi = np.nanpercentile(np.concatenate([dip_a, dip_b]), [0.5, 99.5]) if sel.size else (0, 90)
    if v.inclination_deg is not None:
        lo, hi = min(lo, v.inclination_deg - 1), max(hi, v.inclination_deg + 1)
    cb, nb, w = fd.histogram(dip_b, 50, (lo, hi))
    ca, na, _ = fd.histogram(dip_a, 50, (lo, hi))
    hist = Panel("2d", "histogram", xlabel="dip (deg)", ylabel="samples",
                 traces=[Trace("bars", "before", "#7f7f7f", cb, nb, opacity=0.5, extra={"width": w}),
                         Trace("bars", "after", "#1f77b4", ca, na, opacity=0.7, extra={"width": w})])
    if v.inclination_deg is not None:
        ts.hlines.append((v.inclination_deg, "#d62728", "expected inclination"))
        hist.vlines.append((v.inclination_deg, "#d62728", f"expected inclination {v.inclination_deg:.1f} deg"))
    cap = ("The dip angle between field and horizontal should be constant: a narrow peak after calibration"
           + (", at the red line (the site's expected inclination)." if v.inclination_deg is not None
              else "; give --location to compare it with the World Magnetic Model."))
    return Figure("dip", "Dip angle", cap, [ts, hist])


def residual_figure(v: CalibrationView) -> Figure:
    """Histogram of the relative field-magnitude residual of the samples calibrated on."""
    r = fd.relative_residual_pct(v.mag_cal, v.calibration.field_strength)
    inl = v.classes.used & ~v.classes.rejected
    lo, hi = np.nanpercentile(r[v.classes.used], [0.5, 99.5]) if v.classes.used.any() else (-5, 5)
    ci, ni, w = fd.histogram(r[inl], 60, (lo, hi))
    cr, nr, _ = fd.histogram(r[v.classes.rejected], 60, (lo, hi))
    traces = [Trace("bars", "calibrated on", "#1f77b4", ci, ni, extra={"width": w})]
    if v.classes.rejected.any():
        traces.append(Trace("bars", "rejected", fd.REJECTED_COLOUR, cr, nr, extra={"width": w}))
    return Figure("residual", "Field-magnitude residual",
                  f"(|m_cal| - F) / F: a narrow peak at 0 (RMS {v.calibration.residual_pct:.2f} %); long tails "
                  "or a second peak mean disturbances.",
                  [Panel("2d", "", xlabel="residual (% of the field strength)", ylabel="samples", traces=traces)])


def ellipse_figure(v: CalibrationView) -> Figure:
    """The horizontal ellipse before and after, in the level frame (``2d`` and ``note-2d``)."""
    sel = fd.thin(np.flatnonzero(v.classes.used), MAX_SERIES_POINTS)
    level = (v.calibration.extra or {}).get("level_rotation")
    bx, by = fd.level_xy(v.down[sel], v.mag[sel], level)
    ax_, ay = fd.level_xy(v.down[sel], v.mag_cal[sel], level)
    return Figure("ellipse", "Horizontal field before and after",
                  "As in the application note: the raw horizontal field traces an off-centre ellipse, the "
                  "calibrated one a circle centred on (0, 0).",
                  [Panel("2d", "before (raw)", xlabel="level x (G)", ylabel="level y (G)", equal=True,
                         traces=[Trace("points", "raw", "#7f7f7f", bx, by, size=2)]),
                   Panel("2d", "after (calibrated)", xlabel="level x (G)", ylabel="level y (G)", equal=True,
                         traces=[Trace("points", "calibrated", "#1f77b4", ax_, ay, size=2)])])


def tilt_error_figure(cal, fit=None) -> Figure:
    """Expected heading error against tilt, from the parameter uncertainty.

    Parameters
    ----------
    cal : ecompass.calfile.Calibration
    fit : ecompass.fit.geometric.GeometricFit, optional
        The fit behind ``cal``. Without it, the parameters and covariance the
        file stores (``fit_parameters``) give the same curve; a file without
        them has only its level and 30-degree numbers, and the caption says so.
    """
    from ..fit.uncertainty import fit_from_stored

    e = (cal.quality or {}).get("expected_heading_error_deg", {})
    source = "the fit"
    if fit is None:
        fit = fit_from_stored((cal.extra or {}).get("fit_parameters"))
        source = "the parameters and covariance stored in the calibration file"
    known_only = fit is None
    if not known_only:
        infl = float((cal.extra or {}).get("inflation", 1.0))
        t, err = fd.heading_error_vs_tilt(fit, infl)
        tr = Trace("line", "parameter uncertainty", "#1f77b4", t, err, size=2)
        note = [f"curve from {source}"]
    else:
        t = np.array([0.0, 30.0])
        err = np.array([e.get("level", np.nan), e.get("tilt30", np.nan)], float)
        tr = Trace("points", "parameter uncertainty (from the file)", "#1f77b4", t, err, size=8)
        note = []
    p = Panel("2d", "", xlabel="tilt (deg)", ylabel="expected heading error (deg RMS)", traces=[tr])
    noise = e.get("per_sample_noise")
    top = float(np.nanmax(err)) if np.isfinite(err).any() else 1.0
    if noise is not None and np.isfinite(noise):
        p.hlines.append((float(noise), "#7f7f7f", f"per-sample field noise {noise:.1f} deg"))
        top = max(top, float(noise))
    p.yrange = (0.0, 1.15 * top if top > 0 else 1.0)
    cap = ("What the calibration's parameter uncertainty alone does to the heading at each tilt; the grey "
           "line is the per-sample scatter on top of it.")
    if known_only:
        cap = ("Only two points are known: the calibration file stores the expected heading error level and at "
               "30 deg tilt but not the parameter covariance (a file from an older ecompass), so no curve is "
               "drawn between them; the grey line is the per-sample scatter on top of it.")
    return Figure("tilt-error", "Expected heading error against tilt", cap, [p], notes=note)


def selection_figure(cal) -> Figure:
    """The model-selection table of a calibration (:class:`ecompass.calfile.Calibration`)."""
    ex = cal.extra or {}
    cand = ex.get("candidates", {})
    rows = [[name, f"{c['heading_error_level_deg']:.2f}", f"{c['heading_error_30deg_deg']:.2f}",
             "yes" if c["determined"] else "no", "chosen" if name == cal.model else ""]
            for name, c in cand.items()]
    if not rows:
        rows = [[cal.model, "", "", "", "chosen"]]
    return Figure("selection", "Model selection",
                  "Each candidate's expected heading error from its parameter uncertainty; the simplest "
                  "determined model that held-out samples do not reject is chosen.",
                  [Panel("table", columns=["model", "error level (deg)", "error 30 deg tilt (deg)",
                                           "determined", ""], rows=rows)],
                  notes=[str(s) for s in ex.get("selection", [])])


def calibration_figures(v: CalibrationView) -> list:
    """Every figure of the calibration report, in reading order."""
    figs = [sphere_figure(v), coverage_figure(v), magnitude_figure(v), dip_figure(v), residual_figure(v)]
    if v.calibration.model in ("2d", "note-2d"):
        figs.append(ellipse_figure(v))
    figs += [tilt_error_figure(v.calibration, v.fit), selection_figure(v.calibration)]
    return figs


def refusal_figures(t: np.ndarray, down: np.ndarray, mag: np.ndarray) -> list:
    """Figures of data that could not be calibrated: the raw points and |m| over time.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, g.
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss.
    """
    from ..fit import valid_rows

    ok = np.flatnonzero(valid_rows(down, mag))
    sel = fd.thin(ok, MAX_SPHERE_POINTS)
    m = mag[sel]
    pts = Figure("sphere", "Raw field points",
                 "A calibration needs these points to cover an ellipsoid; a patch, a ring or a line cannot "
                 "determine one (see the reasons above for the motion to add).",
                 [Panel("3d", "raw", xlabel="x (G)", ylabel="y (G)", zlabel="z (G)", equal=True,
                        traces=[Trace("points", "raw samples", "#7f7f7f", m[:, 0], m[:, 1], m[:, 2], size=2)])],
                 notes=[f"{ok.size} usable samples"])
    sel = fd.thin(ok, MAX_SERIES_POINTS)
    mg = Figure("magnitude", "Field magnitude over time",
                "Raw |m|: jumps or drifts here are disturbances or changes of the distortion.",
                [Panel("2d", "", xlabel="t (s)", ylabel="|m| (G)",
                       traces=[Trace("line", "raw", "#7f7f7f", t[sel], fd.magnitude(mag[sel]), size=1)])])
    return [pts, mg]
