"""Exports, tested in both directions.

Forward: export a calibration, read the text back, apply the *target's own*
documented equation to raw readings in the target's units and axes, and
compare with ecompass's corrected field (1e-9 relative; the MotionCal packet
is float32). Reverse: the target's numbers, turned into an ecompass
calibration, give what the target's equation gives.
"""
from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from ecompass import calfile
from ecompass.apply import apply_calibration
from ecompass.calfile import Calibration
from ecompass.cli import main
from ecompass.conventions import Conventions, format_axes, signed_permutations
from ecompass.errors import UserError
from ecompass.export import TARGETS, export, target, to_calibration
from ecompass.export import ardupilot, motioncal, px4
from ecompass.export.common import gauss_per_unit, polar

SYMMETRIC_ONLY = ("px4-params", "ardupilot-params", "motioncal")
FULL = ("json", "c-header", "fusion", "matlab", "nxp")
RTOL = {"motioncal": 1e-6}          # the packet holds float32
AXES = [format_axes(p) for p in signed_permutations()]


def make_cal(matrix, offset, mag_axes="x,y,z", units="gauss", field=0.48):
    conv = Conventions(mag_axes=mag_axes, mag_units=units)
    return Calibration(offset=np.asarray(offset, float), matrix=np.asarray(matrix, float), model="full",
                       conventions=conv, field_strength=field, residual_pct=0.4, samples=500,
                       created="2026-01-01T00:00:00Z", tool="test")


def spd(rng, spread=0.15):
    a = np.eye(3) + spread * rng.normal(size=(3, 3))
    s = a @ a.T
    return s / np.linalg.det(s) ** (1 / 3)


@st.composite
def calibrations(draw, symmetric=True):
    seed = draw(st.integers(0, 2 ** 31 - 1))
    rng = np.random.default_rng(seed)
    m = spd(rng) * draw(st.floats(0.5, 2.0))
    if not symmetric:
        # A turn a calibration file may hold: calfile refuses one past MAX_ROTATION_DEG.
        v = rng.normal(size=3) * 0.05
        cap = np.radians(calfile.MAX_ROTATION_DEG) * 0.9
        v *= min(1.0, cap / max(np.linalg.norm(v), 1e-300))
        m = Rotation.from_rotvec(v).as_matrix() @ m
    offset = rng.normal(size=3) * draw(st.sampled_from([0.0, 0.05, 0.5, 3.0]))
    return make_cal(m, offset, draw(st.sampled_from(AXES)), draw(st.sampled_from(["gauss", "ut", "nt"])))


def raw_samples(seed=0, n=50):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 3)) * 0.6


def round_trip(cal, name, raw_body, **options):
    """ecompass's corrected field and the target's, both in body axes and Gauss."""
    out = export(cal, name, **options)
    mod = target(name)
    nums = mod.parse(out.text)
    g = gauss_per_unit(out.units)
    raw_t = raw_body @ out.axes_map / g            # rows: P^T raw, in the target's units
    back = mod.apply_target(nums, raw_t) @ out.axes_map.T * g
    want = apply_calibration(raw_body, cal.offset, cal.matrix)
    return out, nums, want, back


def rel_err(a, b):
    return float(np.max(np.linalg.norm(a - b, axis=1) / np.linalg.norm(a, axis=1)))


@pytest.mark.parametrize("name", list(TARGETS))
@settings(max_examples=30, deadline=None)
@given(cal=calibrations(symmetric=True))
def test_forward_symmetric_calibration_every_target(name, cal):
    out, _, want, back = round_trip(cal, name, raw_samples())
    assert rel_err(want, back) <= RTOL.get(name, 1e-9)
    assert not any("symmetric" in w for w in out.warnings)     # nothing of the calibration is lost


@pytest.mark.parametrize("name", FULL)
@settings(max_examples=30, deadline=None)
@given(cal=calibrations(symmetric=False))
def test_forward_full_matrix_targets_take_any_matrix(name, cal):
    out, _, want, back = round_trip(cal, name, raw_samples(1))
    assert rel_err(want, back) <= 1e-9
    assert out.warnings == []


@pytest.mark.parametrize("name", FULL + SYMMETRIC_ONLY)
@settings(max_examples=20, deadline=None)
@given(cal=calibrations(symmetric=True), axes=st.sampled_from(["body", "sensor"]))
def test_reverse_numbers_back_to_an_ecompass_calibration(name, cal, axes):
    if name == "json":
        axes = None
    out = export(cal, name, axes=axes)
    nums = target(name).parse(out.text)
    b, m = to_calibration(name, nums, out.units, out.axes_map)
    tol = RTOL.get(name, 1e-12)
    assert np.allclose(m, cal.matrix, rtol=0, atol=tol * np.abs(cal.matrix).max())
    assert np.allclose(b, cal.offset, rtol=0, atol=tol * (1 + np.abs(cal.offset).max()))


@pytest.mark.parametrize("name", SYMMETRIC_ONLY)
def test_symmetric_only_targets_warn_about_the_lost_rotation(name):
    rng = np.random.default_rng(4)
    s = spd(rng)
    r = Rotation.from_rotvec([0.0, 0.0, np.radians(3.0)]).as_matrix()
    cal = make_cal(r @ s, [0.1, -0.2, 0.05])
    out, _, want, back = round_trip(cal, name, raw_samples(2))
    assert len(out.warnings) == 1
    w = out.warnings[0]
    assert "not symmetric" in w and "3 deg rotation" in w and "c-header" in w
    # Magnitudes are kept, directions turn by the rotation that was dropped.
    assert np.allclose(np.linalg.norm(back, axis=1), np.linalg.norm(want, axis=1), rtol=1e-6)
    cosang = np.einsum("ij,ij->i", back, want) / (np.linalg.norm(back, axis=1) * np.linalg.norm(want, axis=1))
    angles = np.degrees(np.arccos(np.clip(cosang, -1, 1)))
    assert angles.max() <= 3.0 + 1e-6 and angles.max() > 2.0
    assert np.allclose(back, apply_calibration(raw_samples(2), cal.offset, s), rtol=1e-6, atol=1e-9)


def test_polar_decomposition():
    rng = np.random.default_rng(7)
    s = spd(rng)
    r = Rotation.from_rotvec([0.02, -0.04, 0.03]).as_matrix()
    rr, ss = polar(r @ s)
    assert np.allclose(rr, r) and np.allclose(ss, s)


# ------------------------------------------------------------- target-specific known answers


def test_px4_known_answer_and_file_layout():
    s = np.array([[1.1, 0.02, -0.03], [0.02, 0.95, 0.04], [-0.03, 0.04, 1.0]])
    cal = make_cal(s, [0.1, -0.2, 0.3])
    out = export(cal, "px4-params", instance=2)
    n = out.numbers
    assert n["CAL_MAG2_XOFF"] == 0.1 and n["CAL_MAG2_YOFF"] == -0.2 and n["CAL_MAG2_ZOFF"] == 0.3   # subtracted
    assert (n["CAL_MAG2_XSCALE"], n["CAL_MAG2_YSCALE"], n["CAL_MAG2_ZSCALE"]) == (1.1, 0.95, 1.0)
    assert (n["CAL_MAG2_XODIAG"], n["CAL_MAG2_YODIAG"], n["CAL_MAG2_ZODIAG"]) == (0.02, -0.03, 0.04)
    lines = [x for x in out.text.splitlines() if not x.startswith("#")]
    assert len(lines) == 9
    assert all(len(x.split("\t")) == 5 and x.startswith("1\t1\tCAL_MAG2_") and x.endswith("\t9") for x in lines)
    assert "# Vehicle-Id Component-Id Name Value Type" in out.text
    assert any("CAL_MAG2_ID" in x for x in out.notes)
    with pytest.raises(UserError, match="0..3"):
        export(cal, "px4-params", instance=4)
    with pytest.raises(UserError, match="gauss"):
        export(cal, "px4-params", units="ut")


def test_ardupilot_adds_its_offsets_in_milligauss():
    s = np.array([[1.1, 0.02, -0.03], [0.02, 0.95, 0.04], [-0.03, 0.04, 1.0]])
    cal = make_cal(s, [0.1, -0.2, 0.3])
    n = export(cal, "ardupilot-params").numbers
    assert n["COMPASS_OFS_X"] == pytest.approx(-100.0) and n["COMPASS_OFS_Z"] == pytest.approx(-300.0)
    assert (n["COMPASS_DIA_X"], n["COMPASS_DIA_Y"], n["COMPASS_DIA_Z"]) == (1.1, 0.95, 1.0)
    assert (n["COMPASS_ODI_X"], n["COMPASS_ODI_Y"], n["COMPASS_ODI_Z"]) == (0.02, -0.03, 0.04)
    assert n["COMPASS_SCALE"] == 1.0
    n3 = export(cal, "ardupilot-params", instance=2).numbers
    assert "COMPASS_OFS3_X" in n3 and "COMPASS_DIA3_Y" in n3 and "COMPASS_ODI3_Z" in n3 and "COMPASS_SCALE3" in n3


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10 ** 6), scale=st.floats(0.5, 2.0))
def test_ardupilot_reverse_with_its_scale_rule(seed, scale):
    rng = np.random.default_rng(seed)
    s = spd(rng)
    ofs = rng.normal(size=3) * 200
    nums = {"COMPASS_OFS2_X": ofs[0], "COMPASS_OFS2_Y": ofs[1], "COMPASS_OFS2_Z": ofs[2],
            "COMPASS_DIA2_X": s[0, 0], "COMPASS_DIA2_Y": s[1, 1], "COMPASS_DIA2_Z": s[2, 2],
            "COMPASS_ODI2_X": s[0, 1], "COMPASS_ODI2_Y": s[0, 2], "COMPASS_ODI2_Z": s[1, 2],
            "COMPASS_SCALE2": scale}
    raw = rng.normal(size=(20, 3)) * 500
    b, m = ardupilot.from_numbers(nums)
    assert np.allclose(apply_calibration(raw, b, m), ardupilot.apply_target(nums, raw), rtol=1e-12, atol=1e-9)
    used = scale if 0.85 <= scale <= 1.4 else 1.0       # ArduPilot ignores a scale outside its limits
    assert np.allclose(m, used * s)
    text = "\n".join(f"{k},{float(v)!r}" for k, v in nums.items())
    assert ardupilot.parse(text) == pytest.approx(nums)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10 ** 6))
def test_px4_reverse(seed):
    rng = np.random.default_rng(seed)
    s = spd(rng)
    b = rng.normal(size=3) * 0.3
    nums = {f"CAL_MAG1_{k}": v for k, v in zip(
        ("XOFF", "YOFF", "ZOFF", "XSCALE", "YSCALE", "ZSCALE", "XODIAG", "YODIAG", "ZODIAG"),
        (*b, s[0, 0], s[1, 1], s[2, 2], s[0, 1], s[0, 2], s[1, 2]))}
    raw = rng.normal(size=(20, 3))
    ob, om = px4.from_numbers(nums)
    assert np.allclose(apply_calibration(raw, ob, om), px4.apply_target(nums, raw), rtol=1e-12, atol=1e-12)
    text = "\n".join(f"1\t1\t{k}\t{float(v)!r}\t9" for k, v in nums.items())
    assert px4.parse(text) == pytest.approx(nums)


def test_motioncal_crc_is_avr_crc16():
    # avr-libc _crc16_update with init 0xFFFF is CRC-16/MODBUS: check value 0x4B37.
    assert motioncal.crc16(b"123456789") == 0x4B37


def test_motioncal_packet_layout():
    s = np.array([[1.1, 0.02, -0.03], [0.02, 0.95, 0.04], [-0.03, 0.04, 1.0]])
    cal = make_cal(s, [0.1, -0.2, 0.3], field=0.45)
    out = export(cal, "motioncal")
    pkt = out.packet
    assert len(pkt) == 68 and pkt[:2] == bytes([117, 84])
    f = struct.unpack("<16f", pkt[2:66])
    assert f[:6] == (0.0,) * 6
    assert f[6:9] == pytest.approx((10.0, -20.0, 30.0))                    # V in uT
    assert f[9] == pytest.approx(45.0)                                     # B in uT
    assert f[10:16] == pytest.approx((1.1, 0.95, 1.0, 0.02, -0.03, 0.04))  # 00, 11, 22, 01, 02, 12
    assert pkt[66] | (pkt[67] << 8) == motioncal.crc16(pkt[:66])
    assert motioncal.crc16(pkt) == 0
    assert f"packet_hex: {pkt.hex()}" in out.text
    cal1 = [x for x in out.text.splitlines() if x.startswith("Cal1:")][0]
    assert cal1 == "Cal1:0.000,0.000,0.000,0.000,0.000,0.000,10.000,-20.000,30.000,45.000"
    # The lines alone read back at their printed precision.
    lines_only = "\n".join(x for x in out.text.splitlines() if x.startswith("Cal"))
    nums = motioncal.parse(lines_only)
    assert np.allclose(nums["invW"], s, atol=5e-5) and np.allclose(nums["V"], [10, -20, 30], atol=5e-4)


def test_motioncal_rejects_a_corrupted_packet():
    out = export(make_cal(np.eye(3), [0.1, 0, 0]), "motioncal")
    bad = bytearray(out.packet)
    bad[30] ^= 0x01
    with pytest.raises(UserError, match="CRC"):
        motioncal.decode_packet(bytes(bad))
    with pytest.raises(UserError, match="68 bytes"):
        motioncal.decode_packet(out.packet[:60])
    with pytest.raises(UserError, match="signature"):
        motioncal.decode_packet(b"\x00" + out.packet[1:])


def test_matlab_uses_the_transpose_for_row_vectors():
    m = Rotation.from_rotvec([0.1, 0.0, 0.0]).as_matrix() @ np.diag([1.1, 0.9, 1.0])
    out = export(make_cal(m, [0.1, 0.2, 0.3]), "matlab")
    assert np.array_equal(out.numbers["A"], m.T)
    assert "A = [" in out.text and "b = [0.1 0.2 0.3];" in out.text


def test_fusion_python_snippet_runs_and_legacy_offset():
    rng = np.random.default_rng(9)
    m, b = spd(rng), np.array([0.1, -0.2, 0.3])
    out = export(make_cal(m, b), "fusion", lang="python")
    ns = {}
    exec(out.text, ns)                                     # the snippet is valid Python
    assert np.array_equal(ns["soft_iron_matrix"], m) and np.array_equal(ns["hard_iron_offset"], b)
    c = export(make_cal(m, b), "fusion").text
    assert "const FusionMatrix softIronMatrix = {" in c and "FusionModelMagnetic" in c
    # Oldest Fusion applied S m - h: its h is S b.
    legacy = [x for x in c.splitlines() if "hardIronBias" in x][0]
    from ecompass.export.common import floats_in

    assert np.allclose(floats_in(legacy.split("=", 1)[1]), m @ b)
    with pytest.raises(UserError, match="--lang"):
        export(make_cal(m, b), "fusion", lang="rust")


def test_c_header_defines_the_calibration_and_conventions():
    cal = make_cal(np.eye(3) * 1.01, [0.1, 0.2, 0.3], mag_axes="y,x,-z", units="ut")
    text = export(cal, "c-header").text
    assert "static const ecompass_calibration ECOMPASS_CALIBRATION = {" in text
    assert "static const signed char ECOMPASS_MAG_AXES[3] = {2, 1, -3};" in text
    assert '#define ECOMPASS_CAL_MAG_UNITS "ut"' in text              # the file's units by default
    assert "{10.0f, 20.0f, 30.0f}" in text
    assert "ECOMPASS_CAL_ACCEL_CONVENTION ECOMPASS_SPECIFIC_FORCE" in text
    gauss = export(cal, "c-header", units="gauss").text
    assert "{0.1f, 0.2f, 0.3f}" in gauss


def test_json_export_is_the_file_itself():
    cal = make_cal(np.eye(3), [0.1, 0.2, 0.3])
    out = export(cal, "json")
    assert json.loads(out.text) == json.loads(calfile.dumps(cal))
    with pytest.raises(UserError, match="json"):
        export(cal, "json", units="ut")


def test_sensor_axes_note():
    cal = make_cal(np.eye(3), [0.1, 0.2, 0.3], mag_axes="y,x,-z")
    out = export(cal, "px4-params")
    assert out.axes == "sensor" and any("own axes" in n for n in out.notes)
    assert out.numbers["CAL_MAG0_XOFF"] == 0.2 and out.numbers["CAL_MAG0_ZOFF"] == -0.3
    assert export(cal, "ardupilot-params").axes == "body"


def test_option_errors():
    cal = make_cal(np.eye(3), [0, 0, 0])
    with pytest.raises(UserError, match="--to"):
        export(cal, "betaflight")
    with pytest.raises(UserError, match="--units"):
        export(cal, "c-header", units="furlongs")
    with pytest.raises(UserError, match="--axes"):
        export(cal, "matlab", axes="world")
    with pytest.raises(UserError, match="--instance"):
        export(cal, "nxp", instance=1)


# ------------------------------------------------------------- CLI


def test_export_cli_writes_and_warns(tmp_path, capsys):
    r = Rotation.from_rotvec([0, 0, np.radians(2.0)]).as_matrix()
    cal = make_cal(r @ np.diag([1.02, 0.98, 1.0]), [0.1, 0.2, 0.3])
    p = tmp_path / "cal.json"
    calfile.save(cal, str(p))
    out = tmp_path / "cal.params"
    assert main(["export", str(p), "--to", "px4-params", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning: px4-params: the calibration matrix is not symmetric" in err and "wrote" in err
    assert px4.parse(out.read_text())["CAL_MAG0_XOFF"] == 0.1
    assert main(["export", str(p), "--to", "c-header"]) == 0
    assert "ECOMPASS_CALIBRATION" in capsys.readouterr().out


@pytest.mark.parametrize("args,words", [
    (["--to", "px4-params", "--units", "ut"], "always in gauss"),
    (["--to", "ardupilot-params", "--instance", "3"], "0..2"),
])
def test_export_cli_user_errors(tmp_path, capsys, args, words):
    p = tmp_path / "cal.json"
    calfile.save(make_cal(np.eye(3), [0, 0, 0]), str(p))
    assert main(["export", str(p), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0]


def test_export_cli_refuses_to_overwrite_its_input(tmp_path, capsys):
    p = tmp_path / "cal.json"
    calfile.save(make_cal(np.eye(3), [0, 0, 0]), str(p))
    before = p.read_text()
    assert main(["export", str(p), "--to", "json", "-o", str(p)]) == 2
    assert p.read_text() == before


def test_export_cli_missing_or_corrupt_calibration(tmp_path, capsys):
    assert main(["export", str(tmp_path / "nope.json"), "--to", "nxp"]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "ecompass-calibration", "version": 1, "offset": [1, 2]')
    assert main(["export", str(bad), "--to", "nxp"]) == 2
    assert "not valid JSON" in capsys.readouterr().err


# ------------------------------------------------------------- real data end to end


def test_px4_and_ardupilot_exports_reproduce_field_directions_on_real_data(tmp_path):
    """Calibrate a real recording, export, and apply PX4's and ArduPilot's own equations."""
    from conftest import shared

    data = shared("broad/01_undisturbed_slow_rotation_A.csv")
    cal_path = tmp_path / "cal.json"
    assert main(["calibrate", data, "--accel-convention", "specific-force", "-o", str(cal_path)]) == 0
    cal = calfile.load(str(cal_path))
    raw = np.genfromtxt(data, delimiter=",", names=True)
    mag = np.column_stack([raw["mx"], raw["my"], raw["mz"]])[::50]      # Gauss, identity axes
    want = apply_calibration(mag, cal.offset, cal.matrix)
    unit = want / np.linalg.norm(want, axis=1, keepdims=True)
    for name, scale in (("px4-params", 1.0), ("ardupilot-params", 1000.0)):
        out = export(cal, name)
        nums = target(name).parse(out.text)
        got = target(name).apply_target(nums, mag * scale) / scale
        if out.warnings:        # an alignment the target cannot hold: only magnitudes must agree
            assert np.allclose(np.linalg.norm(got, axis=1), np.linalg.norm(want, axis=1), rtol=1e-9)
            continue
        g = got / np.linalg.norm(got, axis=1, keepdims=True)
        ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(g, unit), axis=1), np.einsum("ij,ij->i", g, unit)))
        assert ang.max() < 1e-9
        assert np.allclose(got, want, rtol=1e-9, atol=1e-12)
