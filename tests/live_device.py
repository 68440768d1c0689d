"""A simulated IMU for the live tests and bench: a synthetic rotation with known hard and soft iron,
streamed as text lines over a pty pair or UDP on 127.0.0.1, with garbage mixed in."""
from __future__ import annotations

import os
import socket
import threading
import time
import tty

import numpy as np
from scipy.spatial.transform import Rotation

from synth import body_samples, distort

SOFT = np.array([[1.08, 0.04, -0.02], [0.04, 0.93, 0.03], [-0.02, 0.03, 1.01]])
OFFSET = np.array([0.12, -0.07, 0.18])
GARBAGE = ["Booting IMU v1.2...", "Raw:12,34", "\x00\xff\x13garbage", "WARN: mag overflow", "1.0,2.0"]


def rotation_path(n: int, turns: float = 1.0) -> Rotation:
    """Body-to-NED attitudes of a slow tumble that visits the whole sphere of field directions."""
    s = np.linspace(0, turns, n, endpoint=False)
    # Incommensurate rates about the three body axes: the field direction wanders over most of the sphere.
    return Rotation.from_euler("XYZ", np.column_stack([360 * 6.9 * s, 360 * 5.1 * s, 360 * 3 * s]), degrees=True)


def lines(n: int, rate_hz: float, noise_g: float = 0.002, seed: int = 3, garbage_every: int = 37,
          ending: str = "\r\n"):
    """(text lines, number of valid samples): ``t,ax,ay,az,mx,my,mz`` (specific force in g, mag in uT)."""
    down, mag = body_samples(rotation_path(n))
    raw = distort(mag, SOFT, OFFSET, noise_g, seed) * 100.0          # uT
    accel = -down                                                  # specific force, g
    t = np.arange(n) / rate_hz
    out = []
    for i in range(n):
        if garbage_every and i % garbage_every == 5:
            out.append(GARBAGE[(i // garbage_every) % len(GARBAGE)] + ending)
        out.append(f"{t[i]:.4f},{accel[i, 0]:.5f},{accel[i, 1]:.5f},{accel[i, 2]:.5f},"
                   f"{raw[i, 0]:.3f},{raw[i, 1]:.3f},{raw[i, 2]:.3f}{ending}")
    return out


def motioncal_raw_lines(n: int, rate_hz: float) -> list[str]:
    """The samples of :func:`lines` as MotionCal's ``Raw:`` counts (8192/g, 16/(deg/s), 10/uT), no garbage."""
    out = []
    for ln in lines(n, rate_hz, garbage_every=0):
        t, ax, ay, az, mx, my, mz = (float(x) for x in ln.strip().split(","))
        out.append("Raw:%d,%d,%d,0,0,0,%d,%d,%d\r\n" % (round(ax * 8192), round(ay * 8192), round(az * 8192),
                                                        round(mx * 10), round(my * 10), round(mz * 10)))
    return out


class PtyDevice:
    """A serial device on a pseudo-terminal; ``path`` is a symlink that survives a reconnection."""

    def __init__(self, folder):
        self.path = os.path.join(str(folder), "ttyIMU")
        self.received = bytearray()
        self._open()

    def _open(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        tmp = self.path + ".new"
        os.symlink(os.ttyname(self.slave), tmp)
        os.replace(tmp, self.path)

    def write(self, text: str, patience_s: float = 10.0):
        """Write to the device side; gives up (returns False) when the host has not read for ``patience_s``."""
        import select

        data = text.encode("latin-1")
        while data:
            _, w, _ = select.select([], [self.master], [], patience_s)
            if not w:
                return False          # nobody reads the port any more (the host has exited)
            try:
                n = os.write(self.master, data[:1024])
            except BlockingIOError:
                continue
            data = data[n:]
        return True

    def read_available(self, timeout=0.2) -> bytes:
        import select

        end = time.monotonic() + timeout
        while time.monotonic() < end:
            r, _, _ = select.select([self.master], [], [], 0.02)
            if r:
                try:
                    self.received += os.read(self.master, 4096)
                except OSError:
                    break
        return bytes(self.received)

    def start_reader(self):
        """Read what the host sends, in the background (a host's tcdrain waits for it)."""
        self._reading = True

        def loop():
            while self._reading:
                self.read_available(0.1)

        self._reader = threading.Thread(target=loop, daemon=True)
        self._reader.start()

    def stop_reader(self) -> bytes:
        self._reading = False
        self._reader.join()
        return bytes(self.received)

    def disconnect(self):
        os.close(self.slave)
        os.close(self.master)
        os.unlink(self.path)

    def reconnect(self):
        self._open()

    def close(self):
        for fd in (self.slave, self.master):
            try:
                os.close(fd)
            except OSError:
                pass


class UdpDevice:
    """Sends lines as datagrams to 127.0.0.1:port; ``reconnect`` starts a new socket (a new source port)."""

    def __init__(self, port):
        self.port = port
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def write(self, text: str):
        self.sock.sendto(text.encode("latin-1"), ("127.0.0.1", self.port))

    def disconnect(self):
        self.sock.close()

    def reconnect(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def close(self):
        self.sock.close()


def stream(device, text_lines, rate_hz, chunk=10, pause=None, alive=None):
    """Write lines at ``rate_hz`` (``chunk`` lines per write); ``pause()`` is called at the half.

    Stops early when ``alive()`` turns false (the receiver has exited)."""
    n = len(text_lines)
    start = time.monotonic()
    half = n // 2
    for i in range(0, n, chunk):
        if alive is not None and not alive():
            return i
        if pause is not None and i <= half < i + chunk:
            pause()
            start = time.monotonic() - i / rate_hz
        device.write("".join(text_lines[i:i + chunk]))
        delay = start + (i + chunk) / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return n


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def record_rows(path) -> int:
    try:
        with open(path) as f:
            return sum(1 for ln in f if ln[:1] not in ("#", "t", ""))
    except FileNotFoundError:
        return 0


def start_thread(fn, *args):
    th = threading.Thread(target=fn, args=args, daemon=True)
    th.start()
    return th
