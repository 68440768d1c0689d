"""Per-segment calibration on BROAD 32 (a magnet attached from about 38 to 95 s)."""
import json

import numpy as np
import pytest

from conftest import shared
from ecompass import calfile, heading_run, pipeline
from ecompass.orientation_error import orientation_error
from ecompass.segment_calibration import calibrated_field

BROAD32 = "broad/32_disturbed_attached_magnet_1cm"


@pytest.fixture(scope="module")
def run32():
    norm, rec = pipeline.load_normalised(shared(BROAD32 + ".csv"))
    return norm, rec, pipeline.calibrate(norm).calibration


def test_each_segment_gets_its_own_calibration_and_survives_the_file(run32, tmp_path):
    norm, _, cal = run32
    spans = cal.segments["spans"]
    magnet = [s for s in spans if s["t_start"] > 30 and s["t_end"] < 100]
    assert len(magnet) == 1 and magnet[0]["calibrated"]
    # The offset estimated from the reference (DATA.md): (-0.066, -0.013, +0.578) G.
    np.testing.assert_allclose(magnet[0]["offset"], [-0.066, -0.013, 0.578], atol=0.015)
    path = tmp_path / "c.json"
    calfile.save(cal, str(path))
    back = calfile.load(str(path))
    assert back.segments["spans"][1]["offset"] == pytest.approx(magnet[0]["offset"])
    mag, usable, msgs = calibrated_field(norm, back)
    inside = (norm.t > 40) & (norm.t < 93)
    ratio = np.linalg.norm(mag[inside], axis=1) / cal.field_strength
    assert abs(np.median(ratio) - 1) < 0.03 and usable[inside].all()
    # Transitions between segments are not trusted.
    assert not usable[(norm.t > 38.0) & (norm.t < 38.4)].any()
    assert any("own time span" in m for m in msgs)
    # Another recording does not get these time spans.
    other = type(norm)(norm.t[:1000], norm.down[:1000], norm.mag[:1000], None, norm.conventions)
    _, usable2, msgs2 = calibrated_field(other, back)
    assert usable2.all() and "main calibration is applied throughout" in msgs2[0]


def test_fused_heading_through_the_magnet(run32):
    norm, rec, cal = run32
    base = shared(BROAD32 + ".csv")[:-4]
    gyro = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)[:, 1:]
    truth = np.loadtxt(base + "_truth.csv", delimiter=",", skiprows=1)
    ref, mv = truth[:, 4:8], truth[:, 9] > 0
    run = heading_run.run_heading(norm, rec, cal, gyro=gyro, earth="enu")
    err = orientation_error(run.q, ref, mv)
    assert err.heading_rms_deg < 2.5, err
    magnet = (norm.t > 40) & (norm.t < 93)
    assert run.mag_disturbed[magnet].mean() < 0.05       # calibrated, not rejected
    # With the main calibration alone the magnet span is rejected or wrong.
    main_only = type(cal)(**{**cal.__dict__, "segments": None})
    alone = heading_run.run_heading(norm, rec, main_only, gyro=gyro, earth="enu")
    assert alone.mag_disturbed[magnet].mean() > 0.9


def test_without_the_file_parts_the_calibration_is_the_same(run32):
    """calibrate(file_parts=False), as the fleet runs it: no motions still needed, no other segments' fits;
    the calibration and its quality otherwise bit for bit those of the full run."""
    norm, _, cal = run32
    lean = pipeline.calibrate(norm, file_parts=False).calibration
    assert cal.segments and "motion_needed" in cal.quality
    assert lean.segments is None and "motion_needed" not in lean.quality
    assert lean.model == cal.model and lean.field_strength == cal.field_strength
    np.testing.assert_array_equal(lean.offset, cal.offset)
    np.testing.assert_array_equal(lean.matrix, cal.matrix)
    skip = {"motion_needed", "report_lines"}

    def text(q):             # quality holds arrays: compared as their JSON text
        return json.dumps({k: v for k, v in q.items() if k not in skip}, sort_keys=True,
                          default=lambda a: np.asarray(a).tolist())

    assert text(lean.quality) == text(cal.quality)
    # The report lines lose only the motion and segment-calibration lines.
    assert set(lean.quality["report_lines"]) <= set(cal.quality["report_lines"])
