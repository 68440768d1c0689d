"""Calibrating a recording that carries a gyro: the gyro's still-sensor gate is for the dip residual
only; which orientations were visited (planarity, coverage, the axis search) takes every sample."""
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from conftest import shared
from ecompass.fit import fit_calibration
from synth import attitudes, body_samples, distort

BROAD32 = "broad/32_disturbed_attached_magnet_1cm"


def _turned_by_hand(seed=3):
    """Level rests at three nearby headings, and tilted orientations visited only while turning at 2 rad/s."""
    rng = np.random.default_rng(seed)
    moving = attitudes(3000, seed=seed)
    rest = Rotation.from_euler("Z", np.repeat([10.0, 20.0, 30.0], 400)[:, None], degrees=True)
    rot = Rotation.concatenate([rest[:400], moving[:1500], rest[400:800], moving[1500:], rest[800:]])
    down, mag = body_samples(rot, 0.5, 60.0)
    still = np.concatenate([np.ones(400), np.zeros(1500), np.ones(400), np.zeros(1500), np.ones(400)]) > 0
    axis = rng.normal(size=(len(rot), 3))
    gyro = 2.0 * axis / np.linalg.norm(axis, axis=1, keepdims=True) * ~still[:, None]
    b = np.array([0.12, -0.30, 0.21])
    raw = distort(mag, np.diag([1.10, 0.92, 1.04]), b, noise_g=0.002)
    return down, raw, gyro, b, still


def test_tilts_seen_only_while_turning_still_give_a_3d_calibration():
    down, raw, gyro, b, still = _turned_by_hand()
    res = fit_calibration(down, raw, gyro=gyro)
    assert res.model in ("diagonal", "full")
    np.testing.assert_allclose(res.offset, b, atol=0.01)
    # The dip residual used the still samples only, and they cannot determine an alignment.
    assert res.details["static_samples"] == still.sum()
    assert res.details["orientation_samples"] == len(down)
    assert res.details["static_tilt95_deg"] < 1.0
    assert any("alignment: not fitted" in line and "gyro's still ones" in line for line in res.details["selection"])
    # The same samples without the gyro: the same calibration, within the noise.
    plain = fit_calibration(down, raw)
    assert plain.model == res.model and "orientation_samples" not in plain.details
    np.testing.assert_allclose(res.offset, plain.offset, atol=0.005)


def _with_gyro_inline(tmp_path):
    """BROAD 32 with its _gyr.csv columns joined onto each row, written to tmp_path."""
    base = shared(BROAD32 + ".csv")[:-4]
    data = np.loadtxt(base + ".csv", delimiter=",", skiprows=1)
    gyro = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)
    assert np.array_equal(data[:, 0], gyro[:, 0])
    path = tmp_path / "32_inline.csv"
    np.savetxt(path, np.column_stack([data, gyro[:, 1:]]), delimiter=",", fmt="%.6f",
               header="t,ax,ay,az,mx,my,mz,gx,gy,gz", comments="")
    return base, path


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "ecompass", *map(str, args)], capture_output=True, text=True)


@pytest.fixture(scope="module")
def broad32_inline(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("inline")
    base, path = _with_gyro_inline(tmp)
    r = _cli("calibrate", path, "-o", tmp / "g.json")
    plain = _cli("calibrate", base + ".csv", "-o", tmp / "p.json")
    assert plain.returncode == 0, plain.stderr
    return base, path, tmp, r


def test_broad32_with_gyro_columns_calibrates_as_without(broad32_inline):
    base, path, tmp, r = broad32_inline
    assert r.returncode == 0, r.stderr
    g = json.loads((tmp / "g.json").read_text())
    p = json.loads((tmp / "p.json").read_text())
    assert g["conventions"]["mag_axes"] == p["conventions"]["mag_axes"] == "x,y,z"
    assert g["conventions"]["accel_axes"] == p["conventions"]["accel_axes"] == "x,y,z"
    assert g["model"] == p["model"]
    np.testing.assert_allclose(g["offset"], p["offset"], atol=0.005)
    # The magnet's segment gets its own offset (DATA.md: about (-0.066, -0.013, +0.578) G).
    magnet = [s for s in g["segments"]["spans"] if s["t_start"] > 30 and s["t_end"] < 100]
    assert len(magnet) == 1 and magnet[0]["calibrated"]
    np.testing.assert_allclose(magnet[0]["offset"], [-0.066, -0.013, 0.578], atol=0.015)
    # The gyro's still samples give the sharper dip statistics.
    assert g["quality"]["static_samples"] < p["quality"]["static_samples"]
    assert g["quality"]["dip_spread_deg"] < p["quality"]["dip_spread_deg"]
    assert "handedness (gyro): ok" in r.stdout


def test_broad32_with_gyro_columns_fused_heading(broad32_inline):
    from ecompass.orientation_error import orientation_error

    base, path, tmp, r = broad32_inline
    assert r.returncode == 0, r.stderr
    out = tmp / "h.csv"
    h = _cli("heading", path, "--cal", tmp / "g.json", "--earth", "enu", "-o", out)
    assert h.returncode == 0, h.stderr
    assert "fused with VQF" in h.stderr
    head = out.read_text().splitlines()[0].split(",")
    q = np.loadtxt(out, delimiter=",", skiprows=1, usecols=[head.index(c) for c in ("qw", "qx", "qy", "qz")])
    truth = np.loadtxt(base + "_truth.csv", delimiter=",", skiprows=1)
    err = orientation_error(q, truth[:, 4:8], truth[:, 9] > 0)
    assert err.heading_rms_deg < 2.5, err
