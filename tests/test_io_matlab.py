"""MATLAB reader: v5 (scipy) and v7.3 (h5py), BROAD-style named variables or one N x 6/9 matrix."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.io
from conftest import shared

from ecompass import io
from ecompass.errors import UserError

BROAD = "broad/01_undisturbed_slow_rotation_A"
RATE = 285.714


@pytest.fixture(scope="module")
def broad():
    csv = io.read(shared(BROAD + ".csv"))
    gyr = np.loadtxt(shared(BROAD + "_gyr.csv"), delimiter=",", skiprows=1)[:, 1:]
    return csv, gyr


def test_broad_style_variables_with_sampling_rate(tmp_path, broad):
    csv, gyr = broad
    p = tmp_path / "trial.mat"
    scipy.io.savemat(p, {"imu_acc": csv.accel, "imu_gyr": gyr, "imu_mag": csv.mag, "sampling_rate": RATE,
                         "opt_quat": np.zeros((len(csv), 4)), "movement": np.zeros((len(csv), 1))})
    rec = io.read(str(p))
    assert rec.format == "matlab" and rec.has_time
    np.testing.assert_array_equal(rec.accel, csv.accel)
    np.testing.assert_array_equal(rec.mag, csv.mag)
    np.testing.assert_array_equal(rec.gyro, gyr)
    np.testing.assert_allclose(rec.t, np.arange(len(csv)) / RATE)
    assert any("imu_acc" in n and "imu_gyr" in n for n in rec.info["notes"])


def test_named_variables_and_one_matrix(tmp_path, broad):
    csv, gyr = broad
    p = tmp_path / "m.mat"
    scipy.io.savemat(p, {"A": csv.accel[:100], "B": csv.mag[:100], "T": csv.t[:100]})
    with pytest.raises(UserError, match="cannot tell which variables.*--mat-vars"):
        io.read(str(p))
    rec = io.read(str(p), variables="acc=A,mag=B,t=T")
    np.testing.assert_array_equal(rec.mag, csv.mag[:100])
    np.testing.assert_array_equal(rec.t, csv.t[:100])
    # One N x 10 matrix: t, accel, gyro, mag.
    q = tmp_path / "x.mat"
    scipy.io.savemat(q, {"data": np.column_stack([csv.t, csv.accel, gyr, csv.mag])[:50]})
    rec = io.read(str(q))
    np.testing.assert_array_equal(rec.gyro, gyr[:50])
    np.testing.assert_array_equal(rec.mag, csv.mag[:50])


def test_bad_matlab_inputs_are_one_line_errors(tmp_path):
    p = tmp_path / "bad.mat"
    scipy.io.savemat(p, {"imu_acc": np.zeros((10, 3)), "imu_mag": np.zeros((9, 3))})
    with pytest.raises(UserError, match="'imu_mag' has 9 rows but 'imu_acc' has 10"):
        io.read(str(p))
    scipy.io.savemat(p, {"imu_acc": np.zeros((10, 3)), "imu_mag": np.zeros((10, 3), complex)})
    with pytest.raises(UserError, match="complex"):
        io.read(str(p))
    with pytest.raises(UserError, match="unknown key 'accel'"):
        io.read(str(p), variables="accel=x")
    (tmp_path / "txt.mat").write_text("not matlab")
    with pytest.raises(UserError, match="not a MATLAB .mat file"):
        io.read(str(tmp_path / "txt.mat"))
    raw = bytearray(p.read_bytes())
    (tmp_path / "cut.mat").write_bytes(bytes(raw[:200]))
    with pytest.raises(UserError, match="cut.mat"):
        io.read(str(tmp_path / "cut.mat"))


def test_v73_hdf5_file(tmp_path, broad):
    h5py = pytest.importorskip("h5py")
    csv, gyr = broad
    p = tmp_path / "v73.mat"
    # What MATLAB's save -v7.3 writes: a 512-byte text header, then HDF5 with column-major (transposed) arrays.
    with h5py.File(p, "w", userblock_size=512) as h:
        h["imu_acc"] = csv.accel[:200].T
        h["imu_mag"] = csv.mag[:200].T
        h["imu_gyr"] = gyr[:200].T
        h["sampling_rate"] = np.array([[RATE]])
    with open(p, "r+b") as f:
        f.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Dec 14 2026 HDF5 schema 1.00 .".ljust(116))
    rec = io.read(str(p))
    assert rec.info["format_detail"] == "MATLAB v7.3"
    np.testing.assert_array_equal(rec.accel, csv.accel[:200])
    np.testing.assert_array_equal(rec.gyro, gyr[:200])
    np.testing.assert_allclose(rec.t[1], 1 / RATE)
