"""The figure data against the calibration result: points, colours by class, segment boundaries."""
from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import shared
from ecompass import pipeline
from ecompass.coverage import N_REGIONS, coverage_pct, region_index
from ecompass.figures import data as fd
from ecompass.figures.calibration import calibration_figures, from_calibration, from_run
from ecompass.figures.plotly_json import to_json, to_plotly
from ecompass.normalise import normalise
from ecompass.recording import Recording
from synth import attitudes, body_samples, distort

SOFT = np.array([[1.1, 0.05, 0.0], [0.05, 0.92, 0.02], [0.0, 0.02, 1.0]])
OFFSET = np.array([0.08, -0.05, 0.12])


def _synthetic_run(n=3000, disturbed=60, seed=3):
    """A calibration of synthetic data with ``disturbed`` samples pushed off the field by a magnet."""
    rot = attitudes(n, seed=seed)
    down, m = body_samples(rot, 0.5, 60.0)
    raw = distort(m, SOFT, OFFSET, noise_g=0.002, seed=seed)
    hit = np.arange(1000, 1000 + disturbed)
    raw[hit] += np.array([0.2, 0.1, -0.15])
    rec = Recording(np.arange(n) / 50.0, down, raw, source="synthetic",
                    conventions=dict(accel_convention="gravity", mag_units="gauss", accel_units="g",
                                     frame="z-down"))
    norm = normalise(rec)
    return pipeline.calibrate(norm), hit


@pytest.fixture(scope="module")
def synthetic():
    return _synthetic_run()


def test_classes_and_colours_known_answer():
    usable = np.array([1, 1, 0, 1, 1, 1, 1, 1], bool)
    # usable rows 0,1,3,4,5,6,7; segments over usable indices [0,3) -> rows 0,1,3 and [4,7) -> rows 5,6,7
    c = fd.classify(8, usable, [(0, 3), (4, 7)], used_rows=[0, 1, 3], rejected_rows=[1])
    assert c.segment.tolist() == [1, 1, 0, 1, 0, 2, 2, 2]
    assert c.label().tolist() == ["used", "rejected", "", "used", "between", "other-segment",
                                  "other-segment", "other-segment"]
    g = {x.key: x for x in fd.point_groups(c)}
    assert g["used-1"].index.tolist() == [0, 3] and g["used-1"].colour == fd.segment_colour(1)
    assert g["other-2"].index.tolist() == [5, 6, 7] and g["other-2"].colour == fd.segment_colour(2)
    assert g["rejected"].index.tolist() == [1] and g["rejected"].colour == fd.REJECTED_COLOUR
    assert g["between"].index.tolist() == [4] and g["between"].colour == fd.BETWEEN_COLOUR
    assert fd.REJECTED_COLOUR not in fd.SEGMENT_COLOURS


def test_rejected_points_are_the_calibrations(synthetic):
    run, hit = synthetic
    v = from_run(run)
    q = run.calibration.quality
    assert q["rejected"] > 0
    assert int(v.classes.rejected.sum()) == q["rejected"]
    # the magnet samples are among the rejected ones
    assert np.isin(hit, np.flatnonzero(v.classes.rejected)).mean() > 0.9
    assert int(v.classes.used.sum()) == len(run.rows) == run.calibration.samples
    sphere = calibration_figures(v)[0]
    before, after = sphere.panels
    red = [t for t in before.traces if t.colour == fd.REJECTED_COLOUR]
    assert len(red) == 1 and red[0].count() == q["rejected"]
    # the drawn points are the data: raw before, calibrated after
    i = np.flatnonzero(v.classes.rejected)
    assert np.allclose(np.sort(red[0].x), np.sort(run.normalised.mag[i, 0]), atol=1e-12)
    red_after = [t for t in after.traces if t.colour == fd.REJECTED_COLOUR][0]
    assert np.allclose(np.sort(red_after.z), np.sort(v.mag_cal[i, 2]))


def test_fitted_ellipsoid_is_where_the_calibration_maps_to_the_sphere(synthetic):
    run, _ = synthetic
    cal = run.calibration
    x, y, z = fd.ellipsoid_mesh(cal.offset, cal.matrix, cal.field_strength, 10)
    pts = np.stack([x, y, z], -1).reshape(-1, 3)
    r = np.linalg.norm((pts - cal.offset) @ np.asarray(cal.matrix).T, axis=1)
    assert np.allclose(r, cal.field_strength)
    # and the inlier raw points lie near it: |M(m-b)| = F within the residual
    inl = from_run(run).classes
    mc = (run.normalised.mag[inl.used & ~inl.rejected] - cal.offset) @ np.asarray(cal.matrix).T
    assert np.std(np.linalg.norm(mc, axis=1) / cal.field_strength - 1) < 0.02


def test_coverage_cells_match_the_coverage_module(synthetic):
    run, _ = synthetic
    v = from_run(run)
    d = v.mag_cal[v.classes.used][::7]
    cells = fd.coverage_cells(d)
    assert len(cells) == N_REGIONS
    assert sum(c.count for c in cells) == len(d)
    assert 100 - sum(c.empty for c in cells) == pytest.approx(coverage_pct(d))
    # equal area: z extent x longitude extent is the same for every cell (4 pi / 100 on the unit sphere)
    areas = [(c.z1 - c.z0) * np.radians(c.lon1 - c.lon0) for c in cells]
    assert np.allclose(areas, 4 * np.pi / N_REGIONS)
    # each cell's centre falls in that cell
    assert region_index(np.array([c.centre() for c in cells])).tolist() == list(range(N_REGIONS))


def test_coverage_of_half_a_sphere_marks_the_other_half_empty():
    rng = np.random.default_rng(0)
    u = rng.normal(size=(20000, 3))
    u[:, 2] = np.abs(u[:, 2])          # only the upper hemisphere
    cells = fd.coverage_cells(u)
    assert all(c.empty == (c.z1 <= 0) for c in cells)
    v, f = fd.cells_mesh([c for c in cells if c.empty], 2.0)
    assert np.allclose(np.linalg.norm(v, axis=1), 2.0) and v[:, 2].max() <= 1e-12
    assert f.max() < len(v)


def test_spans_known_answer():
    t = np.arange(10) * 0.5
    m = np.array([0, 1, 1, 0, 0, 1, 0, 0, 1, 1], bool)
    assert fd.spans(t, m) == [(0.5, 1.0), (2.5, 2.5), (4.0, 4.5)]
    assert fd.spans(t, np.zeros(10, bool)) == []


@settings(max_examples=50, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=60))
def test_spans_cover_exactly_the_true_samples(bits):
    m = np.array(bits, bool)
    t = np.arange(m.size, dtype=float)
    back = np.zeros(m.size, bool)
    for a, b in fd.spans(t, m):
        back[int(a):int(b) + 1] = True
    assert (back == m).all()


def test_segment_boundaries_known_answer():
    segs = [{"t_start": 0.0, "t_end": 37.9}, {"t_start": 38.5, "t_end": 94.5}, {"t_start": 95.4, "t_end": 166.7}]
    assert fd.segment_boundaries(segs) == [37.9, 38.5, 94.5, 95.4]
    assert fd.segment_boundaries(segs[:1]) == []


def test_broad_32_segments_colours_and_boundaries():
    norm, _ = pipeline.load_normalised(shared("broad/32_disturbed_attached_magnet_1cm.csv"))
    run = pipeline.calibrate(norm)
    q = run.calibration.quality
    assert len(q["segments"]) == 3 and q["segment_used"] == 3
    v = from_run(run)
    # the samples of each segment carry its number; segments 1 and 3 (same state) are calibrated on
    for k, s in enumerate(run.segments, start=1):
        sel = v.classes.segment == k
        assert sel.sum() == s.samples
        assert v.classes.used[sel].all() == (k != 2)
    groups = {g.key: g for g in fd.point_groups(v.classes)}
    assert groups["other-2"].colour == fd.segment_colour(2) != groups["used-1"].colour
    assert groups["other-2"].index.size == run.segments[1].samples
    figs = {f.name: f for f in calibration_figures(v)}
    bounds = [x for x, _, _ in figs["magnitude"].panels[0].vlines]
    assert sorted(bounds) == fd.segment_boundaries(q["segments"])
    assert all(abs(b - 38.1) < 1.0 or abs(b - 95.4) < 1.5 for b in bounds)
    # an existing calibration on the same file gives the same classes (segments matched by time)
    v2 = from_calibration(run.calibration, norm)
    assert (v2.classes.segment == v.classes.segment).mean() > 0.999
    assert (v2.classes.used == v.classes.used).mean() > 0.999


def test_figures_are_json_ready_and_list_every_figure(synthetic):
    run, _ = synthetic
    figs = calibration_figures(from_run(run, inclination_deg=60.0))
    names = [f.name for f in figs]
    assert names == ["sphere", "coverage", "magnitude", "dip", "residual", "tilt-error", "selection"]
    for f in figs:
        assert f.caption and f.title
        d = json.loads(to_json(f))
        assert d["data"] or f.name == "selection"
    tilt = figs[names.index("tilt-error")].panels[0].traces[0]
    e = run.calibration.quality["expected_heading_error_deg"]
    # the curve passes through the report's own level and 30-degree numbers
    assert tilt.y[0] == pytest.approx(e["level"], rel=1e-6)
    assert tilt.y[list(tilt.x).index(30.0)] == pytest.approx(e["tilt30"], rel=1e-6)
    dip = figs[names.index("dip")]
    assert dip.panels[1].vlines[0][0] == 60.0
    assert "scene" in to_plotly(figs[0])["layout"] and "scene2" in to_plotly(figs[0])["layout"]


def test_a_calibration_file_draws_the_same_tilt_curve_as_the_fit(synthetic):
    from ecompass import calfile
    from ecompass.figures.calibration import tilt_error_figure

    run, _ = synthetic
    fresh = tilt_error_figure(run.calibration, run.fit.fit)
    back = calfile.loads(calfile.dumps(run.calibration))
    stored = tilt_error_figure(back)                # no fit: the file's parameters and covariance
    assert stored.panels[0].traces[0].kind == "line"
    assert np.allclose(stored.panels[0].traces[0].y, fresh.panels[0].traces[0].y, rtol=1e-9)
    assert "stored in the calibration file" in stored.notes[0]
    # a file from before: only its two points, and the caption says so
    back.extra.pop("fit_parameters")
    old = tilt_error_figure(back)
    assert old.panels[0].traces[0].x.tolist() == [0.0, 30.0] and old.caption.startswith("Only two points are known")


def test_a_calibration_file_rejects_by_the_fits_own_test(synthetic):
    from ecompass import calfile

    run, hit = synthetic
    v = from_run(run)
    back = calfile.loads(calfile.dumps(run.calibration))
    v2 = from_calibration(back, run.normalised)
    assert v.classes.rejected.any() and (v2.classes.rejected == v.classes.rejected).all()
    assert "stored in the calibration file" in v2.rejection
    back.extra["fit_parameters"].pop("sigma1")            # an older file: |m_cal| against the field noise
    assert "older file" in from_calibration(back, run.normalised).rejection
