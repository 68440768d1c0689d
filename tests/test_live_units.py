"""Live pieces one by one: line splitting, format detection, recorder, thinning, MotionCal numbers, guidance."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass import io
from ecompass.coverage import coverage_pct
from ecompass.errors import UserError
from ecompass.live.engine import LEVELS, level_of
from ecompass.live.guidance import motions, region_centres
from ecompass.live.lineformat import LineDecoder, classify
from ecompass.live.lines import LineSplitter
from ecompass.live.motioncal import motioncal_numbers
from ecompass.live.recorder import Recorder
from ecompass.live.sources import parse_source
from ecompass.live.thinning import ThinnedBuffer, default_angle_deg

LINES = ["Raw:1,2,3,4,5,6,7,8,9", "boot", "", "x,y"]


@settings(max_examples=60, deadline=None)
@given(ending=st.sampled_from(["\r", "\n", "\r\n"]), cuts=st.lists(st.integers(0, 60), max_size=8))
def test_any_chunking_and_line_ending_gives_the_same_lines(ending, cuts):
    text = "".join(x + ending for x in ["Raw:1,2,3,4,5,6,7,8,9", "boot text", "1,2,3,4,5,6"]).encode()
    sp = LineSplitter()
    got, last = [], 0
    for c in sorted(set(cuts)) + [len(text)]:
        got += sp.feed(text[last:c])
        last = c
    got += sp.flush()
    assert [g for g in got if g] == ["Raw:1,2,3,4,5,6,7,8,9", "boot text", "1,2,3,4,5,6"]


def test_classify_kinds():
    assert classify("Raw:1,2,3,4,5,6,7,8,9")[0] == "raw"
    assert classify("Uni:0.1,0.2,9.8,0,0,0,20.5,3.1,-40")[0] == "uni"
    assert classify("1 2 3 4 5 6") == ("columns", 6)
    assert classify("0.01\t1\t2\t3\t4\t5\t6") == ("columns", 7)
    assert classify("1,2,3,4,5") is None            # 5 columns is no format
    assert classify("t,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z")[0] == "header"
    assert classify("hello world") is None


def test_motioncal_raw_lines_with_boot_text_and_echoes():
    dec = LineDecoder()
    lines = ["boot v1", "\x13\xffnoise"] + ["Raw:8192,0,0,16,0,0,100,200,-300"] * 6 + \
            ["Raw:81", "Cal1:0,0,0", "Raw:8192,0,0,16,0,0,100,200,-300"]
    b = dec.feed(lines[:4])
    b2 = dec.feed(lines[4:])
    assert dec.format.name == "motioncal-raw"
    assert len(b) + len(b2) == 7
    allb = b2 if len(b) == 0 else b
    assert np.allclose(allb.accel[0], [1, 0, 0]) and np.allclose(allb.mag[0], [10, 20, -30])
    assert np.allclose(allb.gyro[0], [np.radians(1), 0, 0])
    assert dec.counts["garbage"] == 2 and dec.counts["partial"] == 1 and dec.counts["echo"] == 1


def test_uni_lines_units():
    dec = LineDecoder()
    b = dec.feed(["Uni:0,0,9.81,0.1,0,0,20,0,-40"] * 5)
    assert dec.format.conventions == {"accel_units": "m/s2", "mag_units": "ut"}
    assert len(b) == 5 and np.allclose(b.mag[0], [20, 0, -40]) and np.allclose(b.gyro[0], [0.1, 0, 0])


@pytest.mark.parametrize("sep", [",", "\t", " ", ";"])
@pytest.mark.parametrize("ncol", [6, 7, 9, 10])
def test_number_columns_without_header(sep, ncol):
    row = [str(float(i)) if i % 2 else str(i) for i in range(1, ncol + 1)]
    dec = LineDecoder()
    b = dec.feed([sep.join(row)] * 6)
    assert len(b) == 6 and dec.format.ncol == ncol
    vals = np.arange(1, ncol + 1, dtype=float)
    off = 1 if ncol in (7, 10) else 0
    assert np.allclose(b.accel[0], vals[off:off + 3])
    assert np.allclose(b.mag[0], vals[-3:])
    if off:
        assert b.t[0] == 1.0
    else:
        assert np.isnan(b.t[0])


def test_header_names_columns_in_any_order():
    dec = LineDecoder()
    b = dec.feed(["time_ms,mag_x,mag_y,mag_z,acc_x,acc_y,acc_z"] + ["1000,1,2,3,4,5,6"] * 5)
    assert dec.format.header is not None
    assert np.allclose(b.mag[0], [1, 2, 3]) and np.allclose(b.accel[0], [4, 5, 6]) and b.t[0] == 1.0


def test_recorder_is_read_by_calibrate_and_never_overwrites(tmp_path):
    p = tmp_path / "r.csv"
    r = Recorder(str(p), ["test"])
    t = np.arange(5.0)
    a = np.tile([0.0, 0.0, 1.0], (5, 1))
    g = np.full((5, 3), np.nan)
    m = np.arange(15.0).reshape(5, 3) + 20
    r.add(t, a, g, m)
    r.close()
    rec = io.read(str(p))
    assert len(rec) == 5 and np.allclose(rec.mag, m) and np.allclose(rec.t, t)
    with pytest.raises(UserError, match="exists"):
        Recorder(str(p))


def test_thinning_bounds_memory_and_spacing():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(20000, 3))
    v = v / np.linalg.norm(v, axis=1, keepdims=True) * 50 + [10, -5, 3]
    buf = ThinnedBuffer(200)
    buf.set_sphere(np.array([10, -5, 3.0]), 50.0)
    for i in range(0, len(v), 500):
        buf.add(np.zeros(500), np.tile([0, 0, 1.0], (500, 1)), np.zeros((500, 3)), v[i:i + 500])
    assert buf.n == 200 and buf.mag.shape == (200, 3)
    u = (buf.mag - [10, -5, 3]) / 50
    cos = u @ u.T
    np.fill_diagonal(cos, -1)
    assert np.degrees(np.arccos(cos.max())) >= default_angle_deg(200) - 1e-6
    assert coverage_pct(u) >= 95


def test_motioncal_numbers_known_answers():
    c = np.vstack([region_centres(), -region_centres()])      # antipodal pairs: centred
    perfect = motioncal_numbers(c * 0.5)
    assert perfect["gaps"] == 0 and perfect["variance"] < 1e-9 and perfect["wobble"] < 1e-9
    assert perfect["fit_error"] < 1e-9 and perfect["passes"]
    shifted = motioncal_numbers(c * 0.5 + [0.05, 0, 0])       # offset left in: wobble = 10 %
    assert shifted["wobble"] == pytest.approx(10.0, rel=0.02)
    half = motioncal_numbers(region_centres()[:50])
    assert half["gaps"] == 50.0 and not half["passes"]


def test_guidance_for_level_turns_asks_for_rolls_and_pitches():
    yaw = np.radians(np.arange(0, 360, 2))
    h, z = 0.25, 0.43
    m = np.column_stack([h * np.cos(yaw), -h * np.sin(yaw), np.full(len(yaw), z)])
    out = motions(m, 60.0, limit=10)
    text = " ".join(o["text"] for o in out)
    assert "roll" in text or "upside down" in text or "nose" in text
    assert sum(o["regions"] for o in out) <= 100 - coverage_pct(m)


def test_levels_are_ordered():
    assert LEVELS["excellent"] < LEVELS["good"]
    assert level_of(0.3) == "excellent" and level_of(1.5) == "good" and level_of(3.0) is None
    assert level_of(float("nan")) is None
    assert level_of(0.3, kept=50) is None          # too few kept samples to trust the estimate


@pytest.mark.parametrize("spec,msg", [("serial:", "give the port"), ("serial:/dev/x@fast", "baud"),
                                      ("udp:1234", "udp://HOST:PORT"), ("bogus", "unknown source")])
def test_bad_source_specs_are_one_line_errors(spec, msg):
    with pytest.raises(UserError, match=msg):
        parse_source(spec)


def test_terminal_panel_shows_the_status():
    from live_device import lines

    from ecompass.live.engine import Engine
    from ecompass.live.terminal import coverage_map, render_text

    dec = LineDecoder()
    b = dec.feed(lines(1200, 100, garbage_every=0, ending=""))
    eng = Engine(format_conventions=dec.format.conventions)
    eng.add(b.t, b.accel, b.gyro, b.mag)
    st = eng.refit()
    rows = coverage_map(st.occupied)
    assert sum(r.count("#") + r.count(".") for r in rows) == 100
    assert sum(r.count("#") for r in rows) == int(st.occupied.sum())
    h = {"source": "serial /dev/ttyX", "state": "open", "rate_hz": 100.0, "samples": len(b), "skipped": {"garbage": 3},
         "reconnects": 1, "format": dec.format.describe(), "recorded": len(b)}
    text = render_text(st, h, "good")
    assert f"{st.heading_error_deg:.2f} deg at 30 deg tilt" in text
    assert f"gaps {st.motioncal['gaps']:.1f} %" in text
    assert f"{st.kept} kept samples" in text and "reconnects 1" in text
    for m in st.motions:
        assert m["text"][:40] in text.replace("\n", " ")


def test_health_is_safe_to_read_while_samples_arrive():
    """The views read the rate and the counts from their own threads while the reader counts arrivals."""
    import threading
    import time

    from ecompass.live.session import Session
    from ecompass.live.sources import Source

    class Lines(Source):
        def __init__(self):
            super().__init__("test:lines")
            self.i = 0

        def read(self, timeout):
            self.i += 1
            bad = b"boot text\n" if self.i % 7 == 0 else b""
            return bad + b"".join(b"%d,0,0,1,0.2,0,0.4\n" % (self.i * 3 + k) for k in range(3))

    session = Session(Lines(), {"interval_s": 60.0})
    stop = threading.Event()
    errors = []

    def reader():
        try:
            while not stop.is_set():
                session.step(0.0)
        except Exception as e:        # pragma: no cover - reported below
            errors.append(e)

    import sys

    switch = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)          # switch threads as often as possible: races show up at once
    th = threading.Thread(target=reader)
    th.start()
    try:
        deadline = time.monotonic() + 20
        while session.samples < 2000 and time.monotonic() < deadline:
            time.sleep(0.01)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            h = session.health()
            assert h["rate_hz"] > 0
    finally:
        stop.set()
        th.join()
        sys.setswitchinterval(switch)
        if session.engine is not None:
            session.engine.stop()
    assert errors == []
    assert session.samples > 0
