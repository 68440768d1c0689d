"""ArduPilot DataFlash reader, on logs written by tests/dataflash_writer.py.

There is no real DataFlash log in ../shared/data, so the main test log
carries the real PX4 sample's sensor_combined data (248 Hz IMU, 98 Hz
magnetometer, body FRD, the same conventions as ArduPilot) as IMU and MAG
messages, with ArduPilot's units (milligauss, int16).
"""
from __future__ import annotations

import numpy as np
import pytest
from conftest import shared
from dataflash_writer import IMU, MAG, MAG_OLD, PARM, DataFlashWriter, imu_row, px4_sample_as_dataflash

from ecompass import io
from ecompass.cli import main
from ecompass.errors import UserError

pytest.importorskip("pymavlink")
from pymavlink import DFReader  # noqa: E402

OFS = (-120, 35, 60)      # mG, as ArduPilot logs them (it adds them to the raw field)


@pytest.fixture(scope="module")
def px4_like(tmp_path_factory):
    """The PX4 sample's IMU and magnetometer as an ArduPilot log (binary and text)."""
    w, mag_mg, tm, new = px4_sample_as_dataflash(shared("px4/sample.ulg"), OFS)
    base = tmp_path_factory.mktemp("df")
    return {"bin": w.save(str(base / "px4like.bin")), "log": w.save(str(base / "px4like.log"), text=True),
            "writer": w, "mag_mg": mag_mg[new], "t_mag_us": tm[new]}


def test_pymavlink_parses_the_writer_output(px4_like):
    r = DFReader.DFReader_binary(px4_like["bin"])
    m = r.recv_match(type="MAG")
    assert m.get_type() == "MAG" and m.I == 0
    assert (m.MagX, m.MagY, m.MagZ) == tuple(int(v) for v in px4_like["mag_mg"][0] + np.asarray(OFS))
    assert (m.OfsX, m.OfsY, m.OfsZ) == OFS and m.TimeUS == int(px4_like["t_mag_us"][0])
    p = DFReader.DFReader_binary(px4_like["bin"]).recv_match(type="PARM")
    assert p.Name == "COMPASS_OFS_X" and p.Value == pytest.approx(OFS[0])


def test_numpy_reading_matches_pymavlink_message_by_message(px4_like):
    from ecompass.io.dataflash import _table_binary

    r = DFReader.DFReader_binary(px4_like["bin"])
    tab = _table_binary(r, "IMU")
    r.rewind()
    msgs = []
    while (m := r.recv_match(type="IMU")) is not None:
        msgs.append((m.TimeUS, m.AccX, m.AccY, m.AccZ, m.GyrZ))
    ref = np.asarray(msgs, float)
    assert len(tab["TimeUS"]) == len(ref)
    np.testing.assert_array_equal(tab["TimeUS"], ref[:, 0])
    np.testing.assert_array_equal(np.column_stack([tab["AccX"], tab["AccY"], tab["AccZ"], tab["GyrZ"]]), ref[:, 1:])


def test_reader_gives_the_same_samples_as_the_ulog(px4_like):
    df = io.read(px4_like["bin"])
    ul = io.read(shared("px4/sample.ulg"))
    assert df.format == "dataflash"
    assert df.conventions == {"accel_convention": "specific-force", "accel_units": "m/s2", "mag_units": "mgauss",
                              "frame": "z-down", "accel_axes": "x,y,z", "mag_axes": "x,y,z",
                              "gyro_units": "rad/s"}
    assert df.info["dropped"] == ul.info["dropped"]
    np.testing.assert_allclose(df.t, ul.t, atol=1e-9)
    # The log stores the corrected field: raw + offsets, whole milligauss.
    np.testing.assert_allclose(df.mag, ul.mag * 1000 + np.asarray(OFS), atol=0.5 + 1e-6)
    np.testing.assert_allclose(df.accel, ul.accel, atol=1e-5)
    assert any("already corrected" in n for n in df.info["notes"])
    raw = io.read(px4_like["bin"], raw_mag=True)
    np.testing.assert_allclose(raw.mag, df.mag - np.asarray(OFS), atol=1e-9)
    assert raw.info["mag_values"] == "raw"


def test_text_log_reads_like_the_binary_one(px4_like):
    txt = io.read(px4_like["log"])
    b = io.read(px4_like["bin"])
    assert txt.info["format_detail"].endswith("text") and b.info["format_detail"].endswith("binary")
    np.testing.assert_allclose(txt.t, b.t)
    np.testing.assert_allclose(txt.mag, b.mag)
    np.testing.assert_allclose(txt.accel, b.accel, rtol=1e-6)


def _synthetic(path, n=200, old_names=False, params=(), healthy=None, mot=(0, 0, 0), raw=None, ofs=(0, 0, 0),
               text=False):
    """A small log: IMU at 400 Hz, MAG at 100 Hz (instance 0, plus instance 1 with other values)."""
    w = DataFlashWriter()
    w.define(*PARM)
    w.define(*IMU)
    if old_names:
        w.define(*MAG_OLD)
        w.define("MAG2", MAG_OLD[1], MAG_OLD[2])
    else:
        w.define(*MAG)
    for name, value in params:
        w.write("PARM", 0, name, float(value), 0.0)
    if raw is None:
        raw = np.column_stack([200 + 50 * np.sin(np.arange(n) / 9), 50 * np.cos(np.arange(n) / 9), 400 + 0 * np.arange(n)])
    for k in range(4 * n + 8):
        w.write("IMU", *imu_row(1000 + 2500 * k, [0, 0, 0.1], [0.3, -0.2, -9.8]))
    for k in range(n):
        t = 5000 + 10000 * k
        v = [int(round(x)) for x in raw[k]]
        h = 1 if healthy is None else int(healthy[k])
        if old_names:
            w.write("MAG", t, *v, *ofs, *mot, h, t)
            w.write("MAG2", t, *(np.asarray(v) + 7 + k % 3), *ofs, *mot, h, t)
        else:
            w.write("MAG", t, 0, *v, *ofs, *mot, h, t)
            w.write("MAG", t, 1, *(np.asarray(v) + 7 + k % 3), *ofs, *mot, h, t)
    return w.save(str(path), text=text)


def test_instances_in_new_and_old_message_layouts(tmp_path):
    for old in (False, True):
        p = _synthetic(tmp_path / f"inst{old}.bin", old_names=old)
        r0 = io.read(p)
        r1 = io.read(p, instance=1)
        assert r1.info["topics"]["mag"] == ("MAG2" if old else "MAG[I=1]")
        assert r0.info["compass_instances"] == [0, 1]
        np.testing.assert_allclose(r1.mag[:, 2] - r0.mag[:, 2], 7 + np.arange(len(r0)) % 3)
        with pytest.raises(UserError, match=r"no compass instance 2 \(the log has instances 0, 1\)"):
            io.read(p, instance=2)


def test_raw_field_undoes_offsets_soft_iron_scale_and_motor_offsets(tmp_path):
    # ArduPilot: stored = S k (raw + ofs) + motor; the reader must invert exactly that.
    n = 150
    rng = np.random.default_rng(3)
    raw = rng.normal(0, 250, size=(n, 3))
    ofs = np.array([-80, 45, 120])
    mot = np.array([3, -2, 5])
    s = np.array([[1.05, 0.02, -0.01], [0.02, 0.97, 0.03], [-0.01, 0.03, 1.01]])
    k = 1.1
    stored = (s @ (k * (raw + ofs)).T).T + mot
    params = [("COMPASS_DIA_X", 1.05), ("COMPASS_DIA_Y", 0.97), ("COMPASS_DIA_Z", 1.01),
              ("COMPASS_ODI_X", 0.02), ("COMPASS_ODI_Y", -0.01), ("COMPASS_ODI_Z", 0.03), ("COMPASS_SCALE", k)]
    p = _synthetic(tmp_path / "si.bin", n=n, params=params, raw=stored, ofs=tuple(ofs), mot=tuple(mot))
    got = io.read(p, raw_mag=True)
    assert len(got) == n
    # int16 storage: half a milligauss, through S^-1 / k.
    np.testing.assert_allclose(got.mag, raw, atol=0.6)
    stored_back = io.read(p)
    np.testing.assert_allclose(stored_back.mag, np.round(stored), atol=1e-9)
    assert any("S^-1 (stored - motor offsets) / k - offsets" in n_ for n_ in got.info["notes"])


def test_unhealthy_compass_samples_are_dropped(tmp_path):
    healthy = np.ones(200, int)
    healthy[50:80] = 0
    rec = io.read(_synthetic(tmp_path / "h.bin", healthy=healthy))
    assert rec.info["dropped"]["nan"] == 30
    assert any("unhealthy" in n for n in rec.info["notes"])


def test_a_log_cut_mid_message_is_read_with_a_note(px4_like, tmp_path):
    blob = open(px4_like["bin"], "rb").read()
    p = tmp_path / "cut.bin"
    p.write_bytes(blob[: len(blob) // 2 + 7])
    rec = io.read(str(p))
    assert 2000 < len(rec) < 4000
    assert any("truncated" in n for n in rec.info["notes"])


@pytest.mark.parametrize("how", ["cut-early", "garbage", "empty", "bad-after-header", "text-cut"])
def test_broken_logs_give_one_line_errors(px4_like, tmp_path, capsys, how):
    blob = open(px4_like["bin"], "rb").read()
    noise = bytes(np.random.default_rng(7).integers(0, 256, 4000, dtype=np.uint8))
    ext = ".log" if how == "text-cut" else ".bin"
    data = {"cut-early": blob[:1000], "garbage": noise, "empty": b"", "bad-after-header": b"\xa3\x95" + noise,
            "text-cut": open(px4_like["log"], "rb").read()[:1000]}[how]
    p = tmp_path / (how + ext)
    p.write_bytes(data)
    code = main(["heading", str(p), "-o", str(tmp_path / "o.csv")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and str(p) in err and "Traceback" not in err


def test_imu_stream_is_the_imu_messages_at_their_own_rate(px4_like):
    df = io.read(px4_like["bin"])
    ul = io.read(shared("px4/sample.ulg"))
    assert df.conventions["gyro_units"] == "rad/s"
    assert len(df.imu) == len(ul.imu) > 2 * len(df)
    np.testing.assert_allclose(df.imu.t, ul.imu.t, atol=1e-9)
    np.testing.assert_allclose(df.imu.gyro, ul.imu.gyro, rtol=1e-6, atol=1e-6)     # float32 in the log
    np.testing.assert_allclose(df.imu.accel, ul.imu.accel, rtol=1e-6, atol=1e-5)


def test_singular_soft_iron_in_the_log_parameters_is_a_clean_error(tmp_path):
    n = 60
    raw = np.random.default_rng(4).normal(0, 250, size=(n, 3))
    params = [("COMPASS_DIA_X", 1.0), ("COMPASS_DIA_Y", 1.0), ("COMPASS_DIA_Z", 1.0),
              ("COMPASS_ODI_X", 1.0), ("COMPASS_ODI_Y", 1.0), ("COMPASS_ODI_Z", 1.0)]
    p = _synthetic(tmp_path / "sing.bin", n=n, params=params, raw=raw)
    with pytest.raises(UserError, match=r"sing\.bin: --ardupilot-raw: .*singular soft-iron matrix.*drop --ardupilot-raw"):
        io.read(p, raw_mag=True)
    assert len(io.read(p)) == n          # the stored field is still there
