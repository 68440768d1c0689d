"""``ecompass live mavlink:...`` against a simulated ArduPilot on UDP 127.0.0.1 (pymavlink both sides)."""
from __future__ import annotations

import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from live_device import OFFSET, SOFT, free_udp_port, rotation_path
from synth import body_samples, distort

mavutil = pytest.importorskip("pymavlink.mavutil")
ECOMPASS = [sys.executable, "-m", "ecompass"]
STUCK = "COMPASS_ODI_Z"      # the simulated autopilot refuses this one (reads back its old value)


class Autopilot:
    """Sends HEARTBEAT and HIGHRES_IMU, answers PARAM_SET and PARAM_REQUEST_READ with PARAM_VALUE."""

    def __init__(self, port, rate=200, n=4000):
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
        down, mag = body_samples(rotation_path(n))
        self.mag = distort(mag, SOFT, OFFSET, 0.002, 5)              # gauss
        self.accel = -down * 9.80665                                  # specific force, m/s^2
        self.rate, self.n = rate, n
        self.params = {STUCK: 0.0}
        self.set_count = 0
        self.stop = threading.Event()
        self.th = threading.Thread(target=self.run, daemon=True)

    def run(self):
        i, start = 0, time.monotonic()
        while not self.stop.is_set():
            if i % 50 == 0:
                self.conn.mav.heartbeat_send(2, 3, 0, 0, 4)          # quadrotor, ArduPilot
            k = i % self.n
            a, m = self.accel[k], self.mag[k]
            self.conn.mav.highres_imu_send(int(i * 1e6 / self.rate), a[0], a[1], a[2], 0.0, 0.0, 0.0,
                                           m[0], m[1], m[2], 1013.0, 0.0, 0.0, 20.0, 0x1FFF)
            i += 1
            while True:
                msg = self.conn.recv_match(blocking=False)
                if msg is None:
                    break
                typ = msg.get_type()
                if typ == "PARAM_SET":
                    self.set_count += 1
                    name = msg.param_id
                    if name != STUCK:
                        self.params[name] = msg.param_value
                    self._reply(name)
                elif typ == "PARAM_REQUEST_READ":
                    self._reply(msg.param_id)
            delay = start + i / self.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)

    def _reply(self, name):
        self.conn.mav.param_value_send(name.encode(), float(self.params.get(name, 0.0)), 9, len(self.params), 0)


def test_mavlink_imu_in_parameters_out_and_read_back(tmp_path):
    port = free_udp_port()
    out = tmp_path / "cal.json"
    p = subprocess.Popen(ECOMPASS + ["live", f"mavlink:udpin:127.0.0.1:{port}", "-o", str(out), "--until", "good",
                                     "--send", "--no-terminal", "--timeout", "90"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ap = Autopilot(port)
    try:
        time.sleep(1.0)
        ap.th.start()
        stdout, stderr = p.communicate(timeout=150)
    finally:
        ap.stop.set()
        if p.poll() is None:
            p.kill()
            p.wait()
        ap.th.join(timeout=5)
        ap.conn.close()
    assert out.exists(), stderr
    assert "ardupilot: wrote 10 parameters with PARAM_SET; 1 did not stick" in stdout, stdout + stderr
    assert f"error: {STUCK}: sent" in stdout and "did not stick" in stdout
    assert p.returncode == 1                      # a parameter that did not stick is a failure
    import json

    cal = json.loads(out.read_text())
    assert np.allclose(cal["offset"], OFFSET, atol=0.01)
    # What the autopilot now holds equals the export (COMPASS_OFS = -offset, in milligauss).
    assert ap.params["COMPASS_OFS_X"] == pytest.approx(-cal["offset"][0] * 1000, rel=1e-4)
    assert ap.set_count >= 10
