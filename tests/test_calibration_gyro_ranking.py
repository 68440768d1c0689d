"""The gyro ranks the candidate models at calibrate time (:mod:`ecompass.calibration_gyro_ranking`)."""
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared
from ecompass.calibration_gyro_ranking import GyroScorer, against_none, rank

pytest.importorskip("vqf")

BROAD01 = "broad/01_undisturbed_slow_rotation_A"


def _blocks(level, n=20, seed=0):
    return np.random.default_rng(seed).normal(level, 0.05 * level, n) ** 2


def test_rank_overrules_the_fit_only_for_a_clear_and_stable_gain():
    scores = {"none": (4.0, _blocks(4.0)), "diagonal": (3.0, _blocks(3.0, seed=1))}
    used, stab, rec, line = rank(scores, "none")
    assert used == "diagonal" and rec["preferred"] == "diagonal" and rec["fit_choice"] == "none"
    assert rec["ratio"] == pytest.approx(0.75) and stab == rec["share"] > 0.9
    assert "diagonal is used" in line
    # The other way round: no calibration is clearly better than the fit's.
    used, _, rec, line = rank(scores | {"none": (2.0, _blocks(2.0, seed=2))}, "diagonal")
    assert used == "none" and "none is used (--model diagonal is refused by the same test)" in line
    # The model asked for, judged against none by the same rule: refused.
    refuse, rec, line = against_none({k: scores[k] for k in ("diagonal",)} | {"none": (2.0, _blocks(2.0, seed=2))},
                                     "diagonal")
    assert refuse and rec["witness"] == "gyro" and rec["asked_for"] == "diagonal" and "makes the heading worse" in line
    # Another model preferred to the fit's: --model still gives the fit's choice.
    used, _, rec, line = rank({"none": (4.0, _blocks(4.0)), "offset": (3.5, _blocks(3.5, seed=3)),
                               "diagonal": (2.0, _blocks(2.0, seed=2))}, "offset")
    assert used == "diagonal" and "(--model offset gives the fit's choice)" in line
    # 3 % lower is within the margin: the fit's choice stays, and keeps its own stability.
    close = {"none": (4.0, _blocks(4.0)), "diagonal": (3.88, _blocks(3.88, seed=1))}
    used, stab, rec, line = rank(close, "none")
    assert used == "none" and stab is None and rec["preferred"] == "diagonal" and "none is kept" in line
    # Lower on average but not across the time blocks (one block carries it): kept.
    a = np.full(20, 16.0)
    b = np.full(20, 16.5)
    b[0] = 0.0
    used, _, rec, _ = rank({"none": (4.0, a), "full": (3.7, b)}, "none")
    assert used == "none" and rec["share"] < 0.9
    # The gyro agreeing with the fit.
    used, stab, rec, line = rank({"none": (3.0, a), "full": (3.5, b)}, "none")
    assert used == "none" and stab is None and "prefers the fit's choice" in line


def test_scorer_finds_the_calibration_that_keeps_the_field_still_in_the_earth_frame():
    # A sensor turning about a tilted axis; the field fixed in the earth frame; a rotation of the
    # field in the body (a wrong soft iron) makes its earth-frame azimuth swing with the orientation.
    n, dt = 6000, 0.01
    t = np.arange(n) * dt
    w = np.column_stack([0.9 * np.sin(0.3 * t), 0.7 * np.cos(0.2 * t), 0.8 * np.ones(n)])
    rot = [Rotation.identity()]
    for k in range(1, n):
        rot.append(rot[-1] * Rotation.from_rotvec(w[k - 1] * dt))
    rot = Rotation.concatenate(rot)                      # body to ENU
    field = np.array([0.0, 0.2, -0.4])
    mag = rot.inv().apply(field)
    q6 = rot.as_quat()[:, [3, 0, 1, 2]]
    s = GyroScorer(t, q6, mag, np.ones(n, bool), 1000, [])
    good, blocks = s(np.zeros(3), np.eye(3))
    bad, _ = s(np.zeros(3), Rotation.from_euler("x", 8, degrees=True).as_matrix())
    assert good < 0.01 and bad > 1.0 and len(blocks) == 6


@pytest.fixture(scope="module")
def broad01(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rank")
    base = shared(BROAD01 + ".csv")[:-4]
    data = np.loadtxt(base + ".csv", delimiter=",", skiprows=1)
    gyro = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)
    path = tmp / "01_inline.csv"
    np.savetxt(path, np.column_stack([data, gyro[:, 1:]]), delimiter=",", fmt="%.6f",
               header="t,ax,ay,az,mx,my,mz,gx,gy,gz", comments="")
    r = subprocess.run([sys.executable, "-m", "ecompass", "calibrate", str(path), "-o", str(tmp / "g.json")],
                       capture_output=True, text=True)
    return base, path, tmp, r


def test_broad01_the_gyro_ranks_the_models_and_the_file_records_it(broad01):
    base, path, tmp, r = broad01
    assert r.returncode == 0, r.stderr
    d = json.loads((tmp / "g.json").read_text())
    gm = d["quality"]["gyro_model_check"]
    assert set(gm["scatter_deg"]) >= {"none", "offset"}
    assert gm["used"] == d["model"] and gm["fit_choice"] in gm["scatter_deg"]
    # The factory-calibrated magnetometer: no correction makes the field agree better with the gyro,
    # but not in enough of the 10 s blocks to overrule the fit (the heading's gyro check drops it).
    assert gm["preferred"] == min(gm["scatter_deg"], key=gm["scatter_deg"].get) == "none"
    assert gm["ratio"] < 0.95 and gm["share"] < 0.9 and d["model"] == gm["fit_choice"]
    assert "model (gyro):" in r.stdout and "is kept" in r.stdout


def test_broad01_fused_heading_with_the_gyro_ranked_calibration(broad01):
    from ecompass import calfile, heading_run
    from ecompass.orientation_error import orientation_error

    base, path, tmp, r = broad01
    assert r.returncode == 0, r.stderr
    cal = calfile.load(str(tmp / "g.json"))
    run, _, _ = heading_run.heading_of_file(str(path), cal, "g.json", earth="enu")
    truth = np.loadtxt(base + "_truth.csv", delimiter=",", skiprows=1)
    err = orientation_error(run.q, truth[:, 4:8], truth[:, 9] > 0)
    assert err.heading_rms_deg < 3.5, err         # offline VQF on the recorded field: 3.35


def test_without_a_gyro_nothing_is_ranked(tmp_path):
    from ecompass.cli import main

    out = tmp_path / "p.json"
    assert main(["calibrate", shared(BROAD01 + ".csv"), "-o", str(out)]) == 0
    d = json.loads(out.read_text())
    assert "gyro_model_check" not in d["quality"]


def test_a_short_recording_is_not_ranked():
    from ecompass.calibration_gyro_ranking import MIN_BLOCKS, gyro_scorer

    t = np.arange(0, 10.0 * (MIN_BLOCKS - 1), 0.1)
    z = np.zeros((len(t), 3))
    scorer, why = gyro_scorer(t, z + [0, 0, 1], z + [0.2, 0, 0.4], z, np.ones(len(t), bool))
    assert scorer is None and f"fewer than the {MIN_BLOCKS}" in why


def test_rows_with_gaps_are_not_ranked():
    from ecompass.calibration_gyro_ranking import gyro_scorer

    t = np.concatenate([np.arange(0, 50, 0.1), np.arange(100, 150, 0.1)])
    z = np.zeros((len(t), 3))
    scorer, why = gyro_scorer(t, z + [0, 0, 1], z + [0.2, 0, 0.4], z, np.ones(len(t), bool))
    assert scorer is None and "not evenly spaced" in why


def test_against_none_keeps_the_model_asked_for_unless_none_clearly_wins():
    a = np.full(20, 16.0)
    b = np.full(20, 16.5)
    b[0] = 0.0
    # none lower on average, but one block carries it: the model asked for is kept.
    refuse, rec, line = against_none({"none": (3.7, b), "full": (4.0, a)}, "full")
    assert not refuse and rec["preferred"] == "none" and rec["share"] < 0.9 and "full is kept" in line
    refuse, rec, line = against_none({"none": (5.0, a), "full": (4.0, b)}, "full")
    assert not refuse and rec["preferred"] == "full" and "kept" in line


def _broad01_inline(path, transform):
    """BROAD trial 01 with its gyro columns inline, the magnetometer passed through ``transform``."""
    base = shared(BROAD01 + ".csv")[:-4]
    data = np.loadtxt(base + ".csv", delimiter=",", skiprows=1)
    gyro = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)
    data[:, 4:7] = transform(data[:, 4:7])
    cols = [data, gyro[:, 1:]]
    np.savetxt(path, np.column_stack(cols), delimiter=",", fmt="%.6f",
               header="t,ax,ay,az,mx,my,mz" + (",gx,gy,gz" if len(cols) > 1 else ""), comments="")
    return str(path)


def _seeded_distortion(mag, seed=7):
    # As bench/fusion.py distorts the trials: 0.1-0.4 G hard iron, 10-25 % soft iron.
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=3)
    b = direction / np.linalg.norm(direction) * rng.uniform(0.1, 0.4)
    a = np.eye(3) + np.diag(rng.uniform(-0.25, 0.25, 3))
    off = rng.uniform(-0.1, 0.1, (3, 3))
    return mag @ (a + (off + off.T) / 2 * (1 - np.eye(3))).T + b


def test_distorted_broad01_a_model_asked_for_is_judged_by_the_gyro_as_auto_is(tmp_path, capsys):
    from ecompass.cli import main

    path = _broad01_inline(tmp_path / "d01.csv", _seeded_distortion)
    out = tmp_path / "d.json"
    assert main(["calibrate", path, "--model", "diagonal", "-o", str(out)]) == 0
    q = json.loads(out.read_text())["quality"]
    gm = q["gyro_model_check"]
    assert q["against_none"] == {"model": "diagonal", "witness": "gyro"} and gm["asked_for"] == "diagonal"
    # 25 % soft iron: the raw field's azimuth scatters an order of magnitude more against the gyro.
    assert gm["scatter_deg"]["diagonal"] < 5.0 < 20.0 < gm["scatter_deg"]["none"]
    assert "--model diagonal against no calibration" in capsys.readouterr().out
    # auto picks the same model by the same witness.
    assert main(["calibrate", path, "-o", str(tmp_path / "a.json")]) == 0
    assert json.loads((tmp_path / "a.json").read_text())["model"] == "diagonal"


def test_without_the_gyro_the_dip_test_still_judges_the_model_asked_for(tmp_path, capsys):
    from ecompass.cli import main

    base = shared(BROAD01 + ".csv")[:-4]
    data = np.loadtxt(base + ".csv", delimiter=",", skiprows=1)
    data[:, 4:7] = _seeded_distortion(data[:, 4:7])
    path = tmp_path / "d01_nogyro.csv"
    np.savetxt(path, data, delimiter=",", fmt="%.6f", header="t,ax,ay,az,mx,my,mz", comments="")
    assert main(["calibrate", str(path), "--model", "diagonal", "-o", str(tmp_path / "n.json")]) == 0
    q = json.loads((tmp_path / "n.json").read_text())["quality"]
    assert "against_none" not in q and "gyro_model_check" not in q
    assert any(s.startswith("against no calibration: held-out dip spread") for s in q["selection"])


def test_a_model_that_turns_the_field_against_the_gyro_is_still_refused(tmp_path, capsys):
    from ecompass.cli import main

    def magnitude_only(mag):
        # The field's strength varies with its body-x component while its direction stays right (a site whose
        # field varies from place to place, seen as soft iron): fitting the ellipsoid turns the direction.
        u = mag / np.linalg.norm(mag, axis=1, keepdims=True)
        return mag * (1 + 0.3 * (u[:, 0] ** 2 - 1 / 3))[:, None]

    path = _broad01_inline(tmp_path / "w01.csv", magnitude_only)
    out = tmp_path / "w.json"
    assert main(["calibrate", path, "--model", "diagonal", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the diagonal calibration would make these data worse" in err and "  - gyro: " in err
    assert "diagonal makes the heading worse" in err and not out.exists()


def test_distorted_broad01_offset_model_is_refused_as_too_simple_not_as_an_axis_error(tmp_path, capsys):
    from ecompass.cli import main

    path = _broad01_inline(tmp_path / "d01.csv", _seeded_distortion)
    assert main(["calibrate", path, "--model", "offset", "-o", str(tmp_path / "o.json")]) == 2
    err = capsys.readouterr().err
    assert "the model asked for cannot fit this sensor" in err and "conventions or units are wrong" not in err
    reason = next(ln for ln in err.splitlines() if ln.startswith("  - model:"))
    # The soft iron the offset model leaves is taken up by the rotation tested beside it (18 deg).
    assert "tested beside the offset model" in reason and "--model diagonal or full" in reason
    assert "axis-map or sign error," not in reason and not (tmp_path / "o.json").exists()
