"""End-to-end: ``ecompass live`` against a simulated device on a pty pair and on UDP (127.0.0.1)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from live_device import (OFFSET, SOFT, PtyDevice, UdpDevice, free_udp_port, lines, motioncal_raw_lines, record_rows,
                         stream)

pytest.importorskip("serial")
ECOMPASS = [sys.executable, "-m", "ecompass"]


def _wait(pred, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


class Live:
    """``ecompass live`` in a subprocess, its stderr collected line by line."""

    def __init__(self, source, tmp_path, extra=()):
        self.rec, self.cal = tmp_path / "rec.csv", tmp_path / "live.json"
        self.p = subprocess.Popen(ECOMPASS + ["live", source, "--record", str(self.rec), "-o", str(self.cal),
                                              "--no-terminal", "--timeout", "120", *extra],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.err = []
        self._th = threading.Thread(target=lambda: self.err.extend(iter(self.p.stderr.readline, "")), daemon=True)
        self._th.start()

    def wait_for(self, text, timeout=30):
        _wait(lambda: any(text in ln for ln in self.err) or self.p.poll() is not None, timeout, repr(text))
        assert self.p.poll() is None, "".join(self.err)

    def stop(self):
        self.p.send_signal(signal.SIGINT)      # Ctrl-C: writes the calibration of what was collected
        out = self.p.stdout.read()
        self.p.wait(timeout=60)
        self._th.join(timeout=10)
        return self.p.returncode, out, "".join(self.err)

    def kill(self):
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait()


def _check_against_calibrate(tmp_path, rec, cal):
    live = json.loads(cal.read_text())
    again = tmp_path / "again.json"
    r = subprocess.run(ECOMPASS + ["calibrate", str(rec), "-o", str(again)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    full = json.loads(again.read_text())
    b_live, b_full = np.array(live["offset"]), np.array(full["offset"])
    sig = np.array(live["quality"]["parameter_sigma"]["offset_g"])
    sig_full = np.array(full["quality"]["parameter_sigma"]["offset_g"])
    # Within the reported uncertainty (3 sigma of both estimates).
    assert np.all(np.abs(b_live - b_full) <= 3 * np.hypot(sig, sig_full)), (b_live, b_full, sig)
    m_sig = np.array(live["quality"]["parameter_sigma"]["matrix"])
    m_sig_full = np.array(full["quality"]["parameter_sigma"]["matrix"])
    if live["model"] == full["model"]:
        assert np.all(np.abs(np.array(live["matrix"]) - np.array(full["matrix"]))
                      <= 3 * np.hypot(m_sig, m_sig_full) + 1e-9)
    # And both near the truth the device was built with.
    assert np.allclose(b_live, OFFSET, atol=0.01)
    return live, full


@pytest.mark.parametrize("rate_hz,n", [(100, 600), (1000, 3000)])
def test_pty_device_with_garbage_and_reconnect(tmp_path, rate_hz, n):
    dev = PtyDevice(tmp_path)
    text = lines(n, rate_hz)
    live = Live(f"serial:{dev.path}@115200", tmp_path)
    rec, cal = live.rec, live.cal
    try:
        # Opening a serial port discards what was queued before, as with a real device.
        live.wait_for("live: reading")

        def pull_the_cable():
            # Everything sent so far must be in the recording before the cable is pulled.
            _wait(lambda: record_rows(rec) >= n // 2 - 10, 30, "the first half in the recording")
            dev.disconnect()
            time.sleep(0.6)
            dev.reconnect()
            live.wait_for("reopened")

        stream(dev, text, rate_hz, chunk=max(1, rate_hz // 100), pause=pull_the_cable)
        _wait(lambda: record_rows(rec) >= n, 30, "all samples in the recording")
        code, out, err = live.stop()
    finally:
        live.kill()
        dev.close()
    assert code == 0, err
    assert record_rows(rec) == n                      # nothing received is lost, nothing invented
    assert "garbage" in err or "skipped" in err
    skipped = int(err.split(" lines skipped")[0].rsplit(" ", 1)[-1])
    assert skipped >= n // 37 - 2
    _check_against_calibrate(tmp_path, rec, cal)


def test_udp_device_at_1khz(tmp_path):
    port = free_udp_port()
    n, rate = 3000, 1000
    live = Live(f"udp://127.0.0.1:{port}", tmp_path)
    rec, cal = live.rec, live.cal
    dev = UdpDevice(port)
    try:
        live.wait_for("live: reading")                 # the receiver binds first (UDP does not queue)

        def new_socket():
            _wait(lambda: record_rows(rec) >= n // 2 - 10, 30, "the first half")
            dev.disconnect()
            dev.reconnect()

        stream(dev, lines(n, rate, ending="\n"), rate, chunk=10, pause=new_socket)
        _wait(lambda: record_rows(rec) >= n, 30, "all samples")
        code, out, err = live.stop()
    finally:
        live.kill()
        dev.close()
    assert code == 0, err
    assert record_rows(rec) == n
    _check_against_calibrate(tmp_path, rec, cal)


def test_motioncal_device_receives_the_packet(tmp_path):
    from ecompass import calfile
    from ecompass.export import motioncal

    dev = PtyDevice(tmp_path)
    n, rate = 3000, 500
    # The device speaks MotionCal's protocol: Raw: counts.
    raw_lines = motioncal_raw_lines(n, rate)
    live = Live(f"serial:{dev.path}", tmp_path, extra=("--until", "good", "--send"))
    try:
        live.wait_for("live: reading")
        dev.start_reader()
        stream(dev, raw_lines, rate, chunk=5, alive=lambda: live.p.poll() is None)
        live.p.wait(timeout=120)
        code = live.p.returncode
        got = dev.stop_reader()
    finally:
        live.kill()
        dev.close()
    assert code == 0, "".join(live.err)
    k = got.find(motioncal.SIGNATURE)
    assert k >= 0 and len(got) - k >= motioncal.PACKET_BYTES, got
    pkt = motioncal.decode_packet(got[k:k + motioncal.PACKET_BYTES])      # checks the CRC
    want = motioncal.numbers(calfile.load(str(live.cal)))[0]
    assert np.allclose(pkt["V"], want["V"], atol=1e-4)
    assert np.allclose(pkt["invW"], want["invW"], atol=1e-6)
    assert pkt["B"] == pytest.approx(want["B"], rel=1e-6)
