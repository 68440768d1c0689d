"""``calibrate`` read in chunks: byte-for-byte the whole-file calibration when the file is kept whole, and
the same model within a stated tolerance when it is thinned; the streamed algebraic stage."""
import json

import numpy as np
import pytest

from conftest import shared
from ecompass import calfile, calibrate_stream, pipeline
from ecompass.cli import main
from ecompass.fit import CalibrationRefused
from ecompass.fit.robust import AlgebraicStream, robust_algebraic_fit

BROAD01 = "broad/01_undisturbed_slow_rotation_A.csv"
BROAD32 = "broad/32_disturbed_attached_magnet_1cm.csv"
ROS = "ros1/phidgets_upside_down.csv"


def outcome(run):
    """The calibration file's text, or the refusal."""
    try:
        text = calfile.dumps(run().calibration)
        return "\n".join(line for line in text.splitlines() if '"created"' not in line)
    except CalibrationRefused as e:
        return ("refused", e.summary, tuple(e.reasons))


@pytest.mark.parametrize("rel", [BROAD01, BROAD32, ROS, "px4/sample_ulg.csv"])
def test_a_file_kept_whole_gives_the_whole_file_calibration_byte_for_byte(rel):
    path = shared(rel)
    whole = outcome(lambda: pipeline.calibrate(pipeline.load_for_calibration(path)[0]))
    norm, rec, th = calibrate_stream.load(path, chunk_rows=1000)
    assert th.chunks > 5 and th.every == 1 and th.total == len(rec)
    assert outcome(lambda: calibrate_stream.calibrate(norm, th)) == whole


@pytest.mark.parametrize("rel", [BROAD01, BROAD32])
def test_a_thinned_file_gives_the_same_model_within_a_quarter_of_the_expected_error(rel):
    path = shared(rel)
    wnorm, _ = pipeline.load_for_calibration(path)
    whole = pipeline.calibrate(wnorm).calibration
    norm, _, th = calibrate_stream.load(path, chunk_rows=3000, keep=16384)
    assert th.every == 4 and th.chunks > 10 and len(norm.t) <= 16384
    cal = calibrate_stream.calibrate(norm, th).calibration
    assert cal.model == whole.model and cal.extra["aligned"] == whole.extra["aligned"]
    for k in ("mag_axes", "accel_axes", "accel_convention", "mag_units", "frame"):
        assert getattr(norm.conventions, k) == getattr(wnorm.conventions, k)
    d = pipeline.compute_heading(wnorm, cal).heading_deg - pipeline.compute_heading(wnorm, whole).heading_deg
    d = (d + 180.0) % 360.0 - 180.0
    assert np.sqrt(np.nanmean(d * d)) <= 0.25 * whole.extra["heading_error_level_deg"]
    q = cal.quality["chunked"]
    assert q["rows"] == len(wnorm.t) and q["every"] == 4 and q["kept"] == len(norm.t)
    assert any(line.startswith("chunked: ") for line in cal.quality["report_lines"])
    assert any("algebraic start saw every row" in m for m in norm.messages)


def test_the_kept_rows_are_blocks_spread_evenly_over_the_file():
    path = shared(BROAD01)
    th = calibrate_stream.read_thinned(path, rows=1000, keep=8192, block=16)
    full, _ = pipeline.load_for_calibration(path)
    assert th.total == len(full.t) and len(th.rows) <= 8192
    assert np.all((th.rows // 16) % th.every == 0) and np.all(np.diff(th.rows) > 0)
    # Every block of the stride is there whole, to the end of the file.
    want = np.flatnonzero((np.arange(th.total) // 16) % th.every == 0)
    assert np.array_equal(th.rows, want)
    rec = calibrate_stream.read_thinned(path, rows=10 ** 6, keep=8192, block=16).rec
    assert np.array_equal(rec.mag, th.rec.mag) and np.array_equal(rec.t, th.rec.t)


def ellipsoid_samples(n, seed=0, noise=0.0):
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    a = np.array([[1.2, 0.1, 0.0], [0.1, 0.9, 0.05], [0.0, 0.05, 1.05]])
    b = np.array([0.1, -0.2, 0.3])
    return u @ np.linalg.inv(a).T * 0.5 + b + noise * rng.normal(size=(n, 3)), a / 0.5, b


def test_the_streamed_algebraic_stage_finds_an_exact_ellipsoid_whatever_the_chunks():
    mag, m_true, b_true = ellipsoid_samples(50_000)
    for rows in (50_000, 7_000, 999):
        s = AlgebraicStream(start_rows=5000)
        for i in range(0, len(mag), rows):
            s.add(mag[i:i + rows])
        assert s.samples == len(mag)
        for model in ("full", "diagonal", "offset"):
            out = s.result(model)
            if model == "full":
                b, m = out
                assert np.allclose(b, b_true, atol=1e-9) and np.allclose(m, m_true, atol=1e-8)
            else:
                # The simpler quadrics fit the same matrix: still ellipsoids near the truth.
                assert out is not None and np.allclose(out[0], b_true, atol=0.05)
    b, m = robust_algebraic_fit(mag, "full")
    assert np.allclose(b, b_true, atol=1e-9) and np.allclose(m, m_true, atol=1e-8)


def test_a_disturbed_stretch_loses_its_pull_in_the_stream():
    mag, m_true, b_true = ellipsoid_samples(60_000, noise=0.002)
    mag[40_000:41_000] += [0.3, 0.0, 0.0]              # a magnet passing, in a later chunk
    s = AlgebraicStream(start_rows=10_000)
    for i in range(0, len(mag), 10_000):
        s.add(mag[i:i + 10_000])
    b, _ = s.result("full")
    unweighted, _ = robust_algebraic_fit(mag, "full", iterations=0)
    assert np.linalg.norm(b - b_true) < 0.5 * np.linalg.norm(unweighted - b_true)


def test_the_streamed_start_is_mapped_into_the_normalised_axes_and_units(tmp_path):
    mag, m_true, b_true = ellipsoid_samples(20_000, seed=3)
    n = len(mag)
    acc = np.tile([0.0, 0.0, -1.0], (n, 1)) + np.random.default_rng(4).normal(scale=0.2, size=(n, 3))
    raw = np.column_stack([mag[:, 1], -mag[:, 0], mag[:, 2]]) * 100.0       # uT, y,-x,z
    path = tmp_path / "ut.csv"
    np.savetxt(path, np.column_stack([np.arange(n) * 0.01, acc, raw]), delimiter=",",
               header="t,ax,ay,az,mx,my,mz", comments="")
    norm, _, th = calibrate_stream.load(str(path), chunk_rows=3000, keep=4096, mag_axes="-y,x,z", mag_units="ut",
                                        accel_convention="specific-force")
    assert th.every > 1
    b, m = calibrate_stream.algebraic_start(th, norm)("full")
    assert np.allclose(b, b_true, atol=1e-9) and np.allclose(m, m_true, atol=1e-7)


def test_cli_chunked_calibration_file_is_byte_identical(tmp_path):
    data = shared(ROS)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert main(["calibrate", data, "--chunk-rows", "2000", "-o", str(a)]) == 0
    assert main(["calibrate", data, "--chunk-rows", "0", "-o", str(b)]) == 0
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    da.pop("created", None), db.pop("created", None)
    assert da == db


def test_a_bad_row_in_a_later_chunk_is_one_line_naming_the_file_and_row(tmp_path, capsys):
    mag, _, _ = ellipsoid_samples(12_000)
    lines = ["t,ax,ay,az,mx,my,mz"] + [f"{i * 0.01:.2f},0,0,-1,{m[0]:.5f},{m[1]:.5f},{m[2]:.5f}"
                                        for i, m in enumerate(mag)]
    lines[9001] = "90.00,0,0,-1,0.1,oops,0.2"
    path = tmp_path / "bad.csv"
    path.write_text("\n".join(lines) + "\n")
    assert main(["calibrate", str(path), "--chunk-rows", "2000"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "9002" in err[0]


def test_chunk_rows_option_is_checked(tmp_path, capsys):
    data = shared(ROS)
    assert main(["calibrate", data, "--chunk-rows", "-5"]) == 2
    assert "--chunk-rows -5" in capsys.readouterr().err


@pytest.mark.parametrize("kind,opts", [("sphere", {}), ("level", {"planar": True}), ("sphere", {"outliers": 0.05})])
def test_accuracy_scenarios_through_a_file_kept_whole_and_thinned(tmp_path, kind, opts):
    from ecompass.fit import simulate as sim

    rng = np.random.default_rng(1)
    truth = sim.Truth(np.array([0.08, -0.05, 0.12]), sim.soft_iron(0.05, 1, planar=opts.get("planar", False)),
                      np.eye(3), 0.5, 60.0)
    rot = sim.attitudes_sphere(3000, rng) if kind == "sphere" else sim.attitudes_level(3000, rng, 3.0)
    down, raw, _ = sim.samples(rot, truth, rng, 0.002, 0.003, opts.get("outliers", 0.0), (0.05, 1.0))
    path = tmp_path / "s.npy"
    np.save(path, np.column_stack([np.arange(len(raw)) * 0.01, down, raw]))
    conv = dict(accel_convention="gravity", accel_units="g")
    whole = pipeline.calibrate(pipeline.load_for_calibration(str(path), **conv)[0]).calibration
    norm, _, th = calibrate_stream.load(str(path), chunk_rows=500, **conv)
    kept = calibrate_stream.calibrate(norm, th).calibration
    assert th.every == 1 and np.array_equal(kept.offset, whole.offset) and np.array_equal(kept.matrix, whole.matrix)
    norm, _, th = calibrate_stream.load(str(path), chunk_rows=500, keep=1501, **conv)
    thin = calibrate_stream.calibrate(norm, th).calibration
    assert th.every == 2 and thin.model == whole.model
    trot = sim.attitudes_test(2000, np.random.default_rng(2), 30.0)
    tdown, traw, _ = sim.samples(trot, truth, np.random.default_rng(3), 0.002, 0.003)

    def rms(cal):
        from ecompass.apply import apply_calibration
        from ecompass.heading import heading_deg

        e = (heading_deg(tdown, apply_calibration(traw, cal.offset, cal.matrix)) - sim.true_heading_deg(trot)
             + 180.0) % 360.0 - 180.0
        return float(np.sqrt(np.mean(e * e)))

    # Half the samples: the heading error on test attitudes up to 30 deg of tilt moves by at most a quarter
    # of the error the whole-file fit expects at 30 deg.
    assert abs(rms(thin) - rms(whole)) <= 0.25 * whole.extra["heading_error_30deg_deg"] + 0.05
