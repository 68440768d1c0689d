"""The motion still needed for each empty region: regions, words, and the same words everywhere."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ecompass import pipeline
from ecompass.coverage import N_REGIONS, region_index
from ecompass.motion_needed import (cell_centres, empty_regions, motions_for_field, motions_needed,
                                    neighbours)
from ecompass.normalise import normalise
from ecompass.recording import Recording
from synth import attitudes, body_samples, distort

FLU = np.array([1.0, -1.0, -1.0])


def test_neighbours_are_symmetric_and_wrap_around_each_band():
    nb = neighbours()
    assert all(i in nb[j] for i in range(N_REGIONS) for j in nb[i])
    assert len(nb[0]) == 6 and len(nb[99]) == 6             # a pole touches its whole next band
    assert {2, 6} <= set(nb[1]) and {1, 5} <= set(nb[6])    # band 1 (cells 1-6) wraps: 6 touches 1


def test_empty_regions_are_the_connected_groups():
    occ = np.ones(N_REGIONS, bool)
    occ[[0, 1, 2]] = False              # the +z pole and two cells next to it
    occ[[50, 65]] = False               # a band of 16 (cells 50-65): its first and last cell touch
    occ[99] = False
    got = empty_regions(occ)
    assert [g.tolist() for g in got] == [[0, 1, 2], [50, 65], [99]]
    assert empty_regions(np.ones(N_REGIONS, bool)) == []


def test_missing_upside_down_hemisphere_names_upside_down_and_a_full_circle():
    z = cell_centres()[:, 2]
    (m,) = motions_needed(z > 0, 60.0, "z-down")
    assert m.cells.size == 50 and m.text.startswith("turn it upside down (the +z axis up), and turn a full circle")
    # a hemisphere is more than one turn can fill: the words say so
    assert m.text.endswith(f"; one turn enters {m.reached} of its 50 cells: repeat at other tilts") and m.reached < 25
    (m,) = motions_needed(z < 0, 60.0, "z-up")                # z-up: upside down is -z up
    assert m.text.startswith("turn it upside down (the -z axis up), and turn a full circle")
    (m,) = motions_needed(cell_centres()[:, 1] < 0.8, 60.0, "z-down")
    assert m.text == "roll 90 deg right (the -y axis up), and turn a full circle"


def _run(rot, frame):
    down, m = body_samples(rot, 0.5, 60.0)
    raw = distort(m, np.diag([1.05, 0.97, 1.0]), np.array([0.05, -0.02, 0.08]), noise_g=0.002)
    f = FLU if frame == "z-up" else np.ones(3)
    rec = Recording(np.arange(len(down)) / 50.0, down * f, raw * f, source="synthetic",
                    conventions=dict(accel_convention="gravity", mag_units="gauss", accel_units="g", frame=frame))
    return pipeline.calibrate(normalise(rec), model="diagonal")


@pytest.mark.parametrize("frame,up", [("z-down", "+z"), ("z-up", "-z")])
def test_a_recording_never_turned_over_is_told_to_turn_it_over(frame, up):
    run = _run(attitudes(4000, seed=5, max_tilt_deg=90.0), frame)
    q = run.calibration.quality
    texts = [m["text"] for m in q["motion_needed"]]
    assert texts[0].startswith(f"turn it upside down (the {up} axis up), and turn a full circle")
    assert q["motion_needed"][0]["cells"] == sorted(q["motion_needed"][0]["cells"])
    lines = [ln for ln in q["report_lines"] if ln.startswith("motion still needed")]
    assert lines[0] == "motion still needed: " + q["motion_needed"][0]["label"]


def test_a_full_sphere_names_no_motion():
    run = _run(attitudes(4000, seed=6), "z-down")
    q = run.calibration.quality
    assert q["coverage_pct"] == 100 and q["motion_needed"] == []
    assert "motion still needed: none (every region of the sphere has samples)" in q["report_lines"]


def _body_field(roll, pitch, psi, dip):
    """Independent of the module: scipy's Z-Y-X (heading, pitch nose up, roll right side down), body = R^T f."""
    f = np.array([np.cos(np.radians(dip)), 0.0, np.sin(np.radians(dip))])
    return Rotation.from_euler("ZYX", np.column_stack([psi, np.full_like(psi, pitch), np.full_like(psi, roll)]),
                               degrees=True).inv().apply(f)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.booleans(), min_size=N_REGIONS, max_size=N_REGIONS), st.floats(-89, 89),
       st.sampled_from(["z-down", "z-up"]))
# Found in CI: cell 62 alone, reached only by sweeps that graze the equator exactly (z = 0 at one heading).
@example([i in (46, 61, 63, 77, 78) for i in range(N_REGIONS)], 60.0, "z-down")
def test_each_motion_puts_the_field_into_its_region(bits, dip, frame):
    occ = np.array(bits)
    out = motions_needed(occ, dip, frame)
    assert sorted(np.concatenate([m.cells for m in out]).tolist() if out else []) == np.flatnonzero(~occ).tolist()
    f = FLU if frame == "z-up" else np.ones(3)
    for m in out:
        u = _body_field(m.roll_deg, m.pitch_deg, np.arange(0, 360, 1.0), dip) * f
        hit = np.isin(region_index(u), m.cells)
        assert m.reached > 0 and hit.any(), m.label()
        assert m.turn == "turn a full circle" or "magnetic" in m.turn
        # an axis named as up is straight up at that attitude
        d = _body_field(m.roll_deg, m.pitch_deg, np.zeros(1), 90.0)[0] * f     # dip 90: the field is gravity
        if f"(the {m.up_axis} axis up)" in m.text:
            up = np.zeros(3)
            up["xyz".index(m.up_axis[1])] = 1.0 if m.up_axis[0] == "+" else -1.0
            assert np.allclose(-d, up, atol=1e-9), m.text


def test_live_guidance_says_the_same_words():
    from ecompass.live.guidance import motions

    rot = attitudes(3000, seed=2, max_tilt_deg=60.0)
    down, m = body_samples(rot, 0.5, 60.0)
    assert [g["text"] for g in motions(m, 60.0, "z-down", limit=100)] == \
        [x.label() for x in motions_for_field(m, 60.0, "z-down")]


def test_the_coverage_figure_numbers_each_region_with_the_report_words():
    from ecompass.figures.calibration import coverage_figure, from_run
    from ecompass.figures.plotly_json import to_plotly

    run = _run(attitudes(4000, seed=7, max_tilt_deg=60.0), "z-up")
    q = run.calibration.quality
    assert q["motion_needed"]
    fig = coverage_figure(from_run(run))
    lines = [ln for ln in q["report_lines"] if ln.startswith("motion still needed")]
    assert fig.key[:len(lines)] == lines and len(fig.key) == len(q["motion_needed"])
    (labels,) = [t for t in fig.panels[0].traces if t.kind == "labels"]
    assert labels.extra["text"] == [str(m["region"]) for m in q["motion_needed"]]
    assert labels.extra["hover"] == [m["label"] for m in q["motion_needed"]]
    # each number sits on a cell of its own region
    r = np.sqrt(1 - labels.y ** 2)
    u = np.column_stack([r * np.cos(np.radians(labels.x)), r * np.sin(np.radians(labels.x)), labels.y])
    assert all(k in m["cells"] for k, m in zip(region_index(u), q["motion_needed"]))
    drawn = [a for a in to_plotly(fig)["layout"]["annotations"] if a.get("hovertext")]
    assert [a["text"] for a in drawn] == [f"<b>{t}</b>" for t in labels.extra["text"]]
    assert [a["hovertext"] for a in drawn] == labels.extra["hover"]
