"""``ecompass live tcp://...`` against a serial-to-network bridge on 127.0.0.1 that drops once, and
integer counts with ``--mag-scale``/``--accel-scale``."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
import time

import numpy as np

from live_device import OFFSET, lines, record_rows

ECOMPASS = [sys.executable, "-m", "ecompass"]


def test_tcp_bridge_that_drops_once(tmp_path):
    n, rate = 2000, 500
    text = lines(n, rate, ending="\n")
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    rec, out = tmp_path / "rec.csv", tmp_path / "cal.json"
    p = subprocess.Popen(ECOMPASS + ["live", f"tcp://127.0.0.1:{port}", "--record", str(rec), "-o", str(out),
                                     "--no-terminal", "--timeout", "120"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def serve():
        for part in (text[:n // 2], text[n // 2:]):     # one connection per half: the bridge drops once
            conn, _ = srv.accept()
            for i in range(0, len(part), 5):
                conn.sendall("".join(part[i:i + 5]).encode())
                time.sleep(5 / rate)
            if part is text[: n // 2]:
                end = time.monotonic() + 30
                while record_rows(rec) < n // 2 and time.monotonic() < end:
                    time.sleep(0.05)
            conn.close()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        th.join(timeout=90)
        end = time.monotonic() + 30
        while record_rows(rec) < n and time.monotonic() < end:
            time.sleep(0.05)
        p.send_signal(2)
        stdout, stderr = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
        srv.close()
    assert p.returncode == 0, stderr
    assert record_rows(rec) == n
    assert "reopened" in stderr                       # the dropped stream was reconnected
    assert np.allclose(json.loads(out.read_text())["offset"], OFFSET, atol=0.01)


def test_integer_counts_with_scales(tmp_path):
    # A device printing int16 counts: 4096 counts per g, 20 counts per uT.
    rows = []
    for ln in lines(3000, 200, garbage_every=0, ending=""):
        t, ax, ay, az, mx, my, mz = (float(x) for x in ln.split(","))
        rows.append(f"{round(ax * 4096)} {round(ay * 4096)} {round(az * 4096)} "
                    f"{round(mx * 20)} {round(my * 20)} {round(mz * 20)}\n")
    out, rec = tmp_path / "cal.json", tmp_path / "rec.csv"
    r = subprocess.run(ECOMPASS + ["live", "-", "-o", str(out), "--record", str(rec), "--no-terminal",
                                   "--mag-scale", "20", "--mag-units", "ut", "--accel-scale", "4096",
                                   "--accel-units", "g"], input="".join(rows), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    cal = json.loads(out.read_text())
    assert np.allclose(cal["offset"], OFFSET, atol=0.01)
    # The recording is in the scaled units and says which flags calibrate needs.
    head = rec.read_text().splitlines()
    assert any("calibrate with:" in h and "--mag-units ut" in h for h in head if h.startswith("#"))
