"""The live browser view in real headless Chromium against a replayed recording."""
from __future__ import annotations

import json
import urllib.error
import urllib.request

import numpy as np

from browser import open_page
from conftest import shared
from ecompass.live.session import Session
from ecompass.live.sources import parse_source
from ecompass.live.web import WebView


def test_page_shows_the_engines_numbers_and_saves(tmp_path):
    src = shared("broad/01_undisturbed_slow_rotation_A.csv")
    out = tmp_path / "cal.json"
    session = Session(parse_source(f"replay:{src}@40"), {"interval_s": 0.5})
    web = WebView(session, port=0, output=str(out))
    web.start()
    session.start()
    try:
        with open_page(web.url) as b:
            b.page.wait_for_function("window.ecompassLive && window.ecompassLive.health !== null")
            session._thread.join(timeout=60)          # the replay runs to its end
            session.stop()
            st = session.engine.refit()             # the last refit, pushed to the page
            b.page.wait_for_selector(f"body[data-refit='{st.refit}']")
            page = b.page
            assert page.text_content("#points") == str(st.kept)
            drawn = page.evaluate("document.getElementById('sphere').data[0].x.length")
            assert drawn == st.kept
            assert page.text_content("#heading-error") == f"{st.heading_error_deg:.2f}"
            for k, el in (("gaps", "#gaps"), ("variance", "#variance"), ("wobble", "#wobble"),
                          ("fit_error", "#fit-error")):
                assert page.text_content(el) == f"{st.motioncal[k]:.1f} %"
            assert page.text_content("#model") == st.calibration.model
            shown = page.eval_on_selector_all("#guidance li", "els => els.map(e => e.textContent)")
            assert shown == ([m["text"] for m in st.motions] or ["every region has samples"])
            page.click("#save")
            page.wait_for_function("document.getElementById('result').textContent.length > 0")
            assert page.text_content("#result").startswith("wrote")
            saved = json.loads(out.read_text())
            assert np.allclose(saved["offset"], st.calibration.offset)
            shot = b.screenshot("live-browser")
            assert b.console_errors == [], b.console_errors
            assert b.external_requests == [], b.external_requests
        assert shot.stat().st_size > 10000
    finally:
        session.stop()
        web.stop()
        session.close()


def test_token_required_when_not_loopback():
    session = Session(parse_source("udp://127.0.0.1:0"))
    web = WebView(session, bind="0.0.0.0", port=0)
    web.start()
    try:
        assert web.token and f"token={web.token}" in web.url
        base = f"http://127.0.0.1:{web.port}/"
        try:
            urllib.request.urlopen(base)
            raise AssertionError("served without the token")
        except urllib.error.HTTPError as e:
            assert e.code == 403
        assert urllib.request.urlopen(base + f"?token={web.token}").status == 200
        loop = WebView(session, port=0)
        loop.server.server_close()
        assert loop.token is None and loop.loopback     # loopback: no token
    finally:
        web.stop()
        session.close()


def test_send_button_sends_the_packet_to_the_device(tmp_path):
    """A click on Send writes MotionCal's packet of the calibration on the page to the serial device."""
    import time

    from ecompass.export import motioncal
    from live_device import PtyDevice, motioncal_raw_lines, stream

    dev = PtyDevice(tmp_path)
    n, rate = 3000, 1000
    # The device speaks MotionCal's protocol: Raw: counts.
    raw_lines = motioncal_raw_lines(n, rate)
    session = Session(parse_source(f"serial:{dev.path}"), {"interval_s": 0.3})
    web = WebView(session, port=0)
    web.start()
    session.start()
    try:
        dev.start_reader()
        stream(dev, raw_lines, rate, chunk=5)
        deadline = time.monotonic() + 60
        while session.samples < n and time.monotonic() < deadline:
            time.sleep(0.05)
        session.stop()                                  # the reader and the refits; the port stays open
        st = session.engine.refit()
        assert st.run is not None, st.refused
        with open_page(web.url) as b:
            b.page.wait_for_selector(f"body[data-refit='{st.refit}']")
            b.page.wait_for_selector("#send:not([disabled])")
            b.page.click("#send")
            b.page.wait_for_function("document.getElementById('result').textContent.length > 0")
            assert b.page.text_content("#result").startswith("sent MotionCal's 68-byte calibration packet"), \
                b.page.text_content("#result")
            assert b.console_errors == [], b.console_errors
        deadline = time.monotonic() + 10
        while motioncal.SIGNATURE not in bytes(dev.received) and time.monotonic() < deadline:
            time.sleep(0.05)
        got = dev.stop_reader()
    finally:
        session.stop()
        web.stop()
        session.close()
        dev.close()
    k = got.find(motioncal.SIGNATURE)
    assert k >= 0 and len(got) - k >= motioncal.PACKET_BYTES, got
    pkt = motioncal.decode_packet(got[k:k + motioncal.PACKET_BYTES])      # checks the CRC
    want = motioncal.numbers(st.calibration)[0]
    assert np.allclose(pkt["V"], want["V"], atol=1e-4)
    assert np.allclose(pkt["invW"], want["invW"], atol=1e-6)
    assert abs(pkt["B"] - want["B"]) <= 1e-6 * want["B"]
