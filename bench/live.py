"""Live benchmark: the issue's targets for ``ecompass live``, as measured figures.

A script, not a test: ``python bench/live.py [--minutes 10] [--rate 1000]`` (or ``make bench-live``).

1. sample to screen: a UDP device on 127.0.0.1 sends lines at ``--rate``; the
   session reads them and the rich panel is rendered at the terminal view's
   rate; each sample's latency is the time from its send to the first
   rendered panel that counts it (in-process, 20 s).
2. the long run: ``ecompass live udp://...`` in its own process with its
   terminal on a pty (so the rich panel really draws), fed ``--minutes`` of
   lines at ``--rate``; samples lost = sent - recorded; CPU = the child's
   user + system time over the wall time; memory = its RSS over the session.
3. one refit of a full buffer (400 samples, a well-covered sphere).
"""
from __future__ import annotations

import argparse
import os
import resource
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "tests"))

from live_device import OFFSET, SOFT, free_udp_port, lines, record_rows  # noqa: E402
from synth import attitudes, body_samples, distort  # noqa: E402

from ecompass.live.app import REDRAW_HZ  # noqa: E402
from ecompass.live.engine import Engine  # noqa: E402
from ecompass.live.session import Session  # noqa: E402
from ecompass.live.sources import UdpSource  # noqa: E402
from ecompass.live.terminal import render_text  # noqa: E402

TARGETS = {"p95_ms": 100.0, "lost": 0, "refit_ms": 200.0, "cpu_pct": 30.0}


def _sender(port, text, rate, seconds, sent_at=None, stop=None):
    """Send ``text`` lines cyclically at ``rate`` for ``seconds``; returns the number sent."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    chunk = max(1, rate // 100)
    n = int(rate * seconds)
    start = time.monotonic()
    i = 0
    while i < n and not (stop and stop.is_set()):
        k = min(chunk, n - i)
        sock.sendto("".join(text[(i + j) % len(text)] for j in range(k)).encode(), ("127.0.0.1", port))
        if sent_at is not None:
            sent_at.extend([time.monotonic()] * k)
        i += k
        delay = start + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    sock.close()
    return i


def latency(rate, seconds=20.0):
    port = free_udp_port()
    session = Session(UdpSource(f"udp://127.0.0.1:{port}", "127.0.0.1", port), {"interval_s": 0.5})
    session.start()
    text = [ln.split(",", 1)[1] for ln in lines(6000, rate, garbage_every=0, ending="\n")]   # 6 columns, no t
    sent_at, renders = [], []
    th = threading.Thread(target=lambda: _sender(port, text, rate, seconds, sent_at), daemon=True)
    th.start()
    while th.is_alive() or session.samples < len(sent_at):
        time.sleep(1.0 / REDRAW_HZ)
        st = session.engine.status if session.engine else None
        if st is not None:
            render_text(st, session.health(), "good")
            renders.append((time.monotonic(), session.samples))
        if not th.is_alive() and time.monotonic() - sent_at[-1] > 5:
            break
    session.stop()
    session.close()
    sent = np.asarray(sent_at)
    rt = np.array([r[0] for r in renders])
    rc = np.array([r[1] for r in renders])
    # Sample i is on screen at the first render whose count exceeds i (the first LOCK_LINES only after lock).
    first = np.searchsorted(rc, np.arange(len(sent)) + 1, side="left")
    ok = first < len(rt)
    lat = (rt[first[ok]] - sent[ok]) * 1e3
    return lat, len(sent), session.samples


def refit_time(capacity=400, repeats=5):
    # Random attitudes fill every region, so the buffer really is full.
    rot = attitudes(40000, seed=4)
    down, mag = body_samples(rot)
    raw = distort(mag, SOFT, OFFSET, 0.002, 4)
    eng = Engine(capacity=capacity)
    t, gyro = np.arange(len(raw)) / 1000.0, np.full(raw.shape, np.nan)
    eng.add(t[:2000], -down[:2000], gyro[:2000], raw[:2000])
    eng.refit()                           # sets the sphere; the buffer then refines
    eng.add(t, -down, gyro, raw)
    times, cpu = [], []
    for _ in range(repeats):
        c0 = time.thread_time()             # the refit runs in this thread: its CPU time, beside the wall time
        times.append(eng.refit().fit_seconds * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
    return np.array(times), eng.status.kept, np.array(cpu)


def long_run(rate, minutes):
    port = free_udp_port()
    tmp = tempfile.mkdtemp(prefix="ecompass-bench-live-")
    rec = os.path.join(tmp, "rec.csv")
    master, slave = os.openpty()
    os.set_blocking(master, False)
    t0 = time.monotonic()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    p = subprocess.Popen([sys.executable, "-m", "ecompass", "live", f"udp://127.0.0.1:{port}", "--record", rec,
                          "--timeout", str(minutes * 60 + 20)], stdout=slave, stderr=subprocess.PIPE,
                         stdin=subprocess.DEVNULL, text=True)
    os.close(slave)
    line = p.stderr.readline()           # "live: reading ..." once the socket is bound
    assert line.startswith("live: reading"), line
    drain_stop = threading.Event()
    rss = []

    def drain():
        while not drain_stop.is_set():
            try:
                os.read(master, 1 << 16)
            except (BlockingIOError, OSError):
                time.sleep(0.02)

    def watch():
        while p.poll() is None and not drain_stop.is_set():
            try:
                with open(f"/proc/{p.pid}/status") as f:
                    kb = int(next(ln for ln in f if ln.startswith("VmRSS")).split()[1])
                rss.append((time.monotonic() - t0, kb / 1024))
            except (OSError, StopIteration):
                pass
            time.sleep(5)

    threading.Thread(target=drain, daemon=True).start()
    threading.Thread(target=watch, daemon=True).start()
    text = [ln.split(",", 1)[1] for ln in lines(20000, rate, garbage_every=0, ending="\n")]
    sent = _sender(port, text, rate, minutes * 60)
    deadline = time.monotonic() + 30
    while record_rows(rec) < sent and time.monotonic() < deadline:
        time.sleep(0.2)
    p.send_signal(2)
    p.stderr.read()
    p.wait()
    wall = time.monotonic() - t0
    drain_stop.set()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return sent, record_rows(rec), 100 * cpu / wall, rss, wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=int, default=1000, help="samples per second (default 1000)")
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the long run (default 10)")
    a = ap.parse_args()
    print(f"ecompass live benchmark: {a.rate} Hz input, {os.cpu_count()} cores (shared machine)")
    lat, sent, got = latency(a.rate)
    print(f"1. sample to screen at {a.rate} Hz: p50 {np.percentile(lat, 50):.0f} ms, p95 {np.percentile(lat, 95):.0f} ms, "
          f"max {lat.max():.0f} ms over {len(lat)} samples (target p95 <= {TARGETS['p95_ms']:.0f} ms: "
          f"{'met' if np.percentile(lat, 95) <= TARGETS['p95_ms'] else 'NOT met'}); {got} of {sent} received")
    t, kept, cpu = refit_time()
    print(f"2. one refit of a full buffer ({kept} of 400 kept samples): median {np.median(t):.0f} ms, max {t.max():.0f} ms "
          f"over {len(t)} refits (target <= {TARGETS['refit_ms']:.0f} ms: "
          f"{'met' if np.median(t) <= TARGETS['refit_ms'] else 'NOT met'}); CPU time median {np.median(cpu):.0f} ms "
          f"(wall above CPU = waiting for a core; load average {os.getloadavg()[0]:.1f})")
    sent, rec, cpu, rss, wall = long_run(a.rate, a.minutes)
    print(f"3. {a.minutes:g} min at {a.rate} Hz over UDP, rich panel on a pty: sent {sent}, recorded {rec}, lost "
          f"{sent - rec} (target 0: {'met' if sent == rec else 'NOT met'})")
    print(f"4. CPU of the ecompass live process: {cpu:.1f} % of one core over {wall:.0f} s (target <= "
          f"{TARGETS['cpu_pct']:.0f} %: {'met' if cpu <= TARGETS['cpu_pct'] else 'NOT met'})")
    if rss:
        mid = [r for s, r in rss if s > 60] or [r for _, r in rss]
        print(f"5. memory (RSS): {rss[0][1]:.0f} MB at {rss[0][0]:.0f} s, {mid[0]:.0f} MB after a minute, "
              f"{rss[-1][1]:.0f} MB at {rss[-1][0]:.0f} s (growth after the first minute "
              f"{mid[-1] - mid[0]:+.1f} MB)")


if __name__ == "__main__":
    main()
