"""Where a live stream comes from.

``SOURCE`` is one of:

``serial:PORT[@BAUD]``   a serial port (pyserial); a port that vanishes is waited for and reopened
``udp://HOST:PORT``      datagrams received on HOST:PORT (bind address)
``tcp://HOST:PORT``      a TCP server to connect to (a serial-to-network bridge); reconnects
``mavlink:CONNECTION``   pymavlink connection (``udpin:0.0.0.0:14550``, ``/dev/ttyACM0``, ``tcp:host:5760``)
``-``                    standard input
``replay:FILE[@SPEED]``  any file ecompass reads, streamed at its own timestamps x SPEED (0 = at once)

Byte sources return bytes from :meth:`read` (the line decoder parses them);
sample sources (MAVLink, replay) return parsed :class:`~ecompass.live.lineformat.Batch` es
with the units their format defines.
"""
from __future__ import annotations

import os
import re
import select
import socket
import sys
import time

import numpy as np

from ..errors import UserError
from .lineformat import Batch

#: Seconds between attempts to reopen a serial port or reconnect a TCP stream.
RETRY_S = 0.25


class Source:
    """Base class: ``read(timeout)`` returns bytes (byte sources) or a Batch (sample sources)."""

    kind = "bytes"
    #: Units the source's format defines (sample sources).
    conventions: dict = {}

    def __init__(self, spec: str):
        self.spec = spec
        self.finished = False
        self.reconnects = 0
        self.state = "open"
        #: Whether a session's reader thread is reading this source (then nobody else may).
        self.reader_running = False

    def read(self, timeout: float):
        raise NotImplementedError

    def write(self, data: bytes) -> None:
        raise UserError(f"{self.spec}: this source cannot send data back to the device")

    def close(self) -> None:
        pass

    def describe(self) -> str:
        return self.spec


class SerialSource(Source):
    """A serial port (pyserial), reopened when it vanishes."""

    def __init__(self, spec, port, baud=115200, bytesize=8, parity="N", stopbits=1, rtscts=False):
        super().__init__(spec)
        try:
            import serial  # noqa: F401
        except ImportError:
            raise UserError(f"{spec}: serial ports need pyserial: pip install 'ecompass[live]'") from None
        self.port, self.baud = port, int(baud)
        self.settings = dict(bytesize=int(bytesize), parity=parity, stopbits=float(stopbits) if
                             float(stopbits) == 1.5 else int(stopbits), rtscts=bool(rtscts))
        self._ser = None
        self._open(first=True)

    def _open(self, first=False):
        import serial

        try:
            self._ser = serial.Serial(self.port, self.baud, timeout=0, **self.settings)
            self.state = "open"
            return True
        except (serial.SerialException, OSError, ValueError) as e:
            if first:
                raise UserError(f"serial:{self.port}: cannot open ({e}); check the port name "
                                "(ls /dev/tty*; on Windows COM3) and that no other program holds it") from None
            self._ser = None
            return False

    def read(self, timeout):
        import serial

        if self._ser is None:
            self.state = f"waiting for {self.port} to come back"
            time.sleep(min(timeout, RETRY_S))
            if self._open():
                self.reconnects += 1
            return b""
        try:
            r, _, _ = select.select([self._ser.fileno()], [], [], timeout) if hasattr(self._ser, "fileno") \
                else ([True], None, None)
            if not r:
                return b""
            data = self._ser.read(self._ser.in_waiting or 1)
            if not data:
                # select said readable but nothing came: the device is gone.
                raise serial.SerialException("device disconnected")
            return data
        except (serial.SerialException, OSError):
            self._lost()
            return b""

    def _lost(self):
        try:
            self._ser.close()
        except Exception:   # the port is gone already; closing it may fail in any way
            pass
        self._ser = None
        self.state = f"waiting for {self.port} to come back"

    def write(self, data):
        if self._ser is None:
            raise UserError(f"serial:{self.port}: the device is not connected; nothing sent")
        self._ser.write(data)
        self._ser.flush()

    def close(self):
        if self._ser is not None:
            self._ser.close()

    def describe(self):
        s = self.settings
        return f"serial {self.port} at {self.baud} baud, {s['bytesize']}{s['parity']}{s['stopbits']}" + \
            (", RTS/CTS" if s["rtscts"] else "")


class UdpSource(Source):
    """Datagrams received on a bound UDP socket."""

    def __init__(self, spec, host, port):
        super().__init__(spec)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            self.sock.bind((host, int(port)))
        except OSError as e:
            raise UserError(f"{spec}: cannot listen on {host}:{port} ({e.strerror})") from None
        self.address = self.sock.getsockname()
        self.peer = None

    def read(self, timeout):
        r, _, _ = select.select([self.sock], [], [], timeout)
        if not r:
            return b""
        chunks = []
        while True:
            try:
                data, self.peer = self.sock.recvfrom(65536, socket.MSG_DONTWAIT)
            except BlockingIOError:
                break
            chunks.append(data if data.endswith((b"\n", b"\r")) else data + b"\n")
        return b"".join(chunks)

    def write(self, data):
        if self.peer is None:
            raise UserError(f"{self.spec}: no datagram received yet, so there is no device to send to")
        self.sock.sendto(data, self.peer)

    def close(self):
        self.sock.close()

    def describe(self):
        return f"UDP on {self.address[0]}:{self.address[1]}"


class TcpSource(Source):
    """A TCP stream (client), reconnected when it drops."""

    def __init__(self, spec, host, port):
        super().__init__(spec)
        self.host, self.port = host, int(port)
        self.sock = None
        if not self._connect():
            raise UserError(f"{spec}: cannot connect to {host}:{port}; check that the bridge is running")

    def _connect(self):
        try:
            self.sock = socket.create_connection((self.host, self.port), timeout=2)
            self.sock.setblocking(False)
            self.state = "open"
            return True
        except OSError:
            self.sock = None
            return False

    def read(self, timeout):
        if self.sock is None:
            self.state = f"reconnecting to {self.host}:{self.port}"
            time.sleep(min(timeout, RETRY_S))
            if self._connect():
                self.reconnects += 1
            return b""
        r, _, _ = select.select([self.sock], [], [], timeout)
        if not r:
            return b""
        try:
            data = self.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:
            self.sock.close()
            self.sock = None
        return data

    def write(self, data):
        if self.sock is None:
            raise UserError(f"{self.spec}: not connected; nothing sent")
        self.sock.setblocking(True)
        self.sock.sendall(data)
        self.sock.setblocking(False)

    def close(self):
        if self.sock is not None:
            self.sock.close()

    def describe(self):
        return f"TCP {self.host}:{self.port}"


class StdinSource(Source):
    """Standard input (ends the session at end of file)."""

    def __init__(self, spec="-", fd=None):
        super().__init__(spec)
        self.fd = sys.stdin.fileno() if fd is None else fd

    def read(self, timeout):
        r, _, _ = select.select([self.fd], [], [], timeout)
        if not r:
            return b""
        data = os.read(self.fd, 65536)
        if not data:
            self.finished = True
        return data

    def describe(self):
        return "standard input"


class ReplaySource(Source):
    """A file ecompass reads, streamed at its own timestamps divided by ``speed``."""

    kind = "samples"

    def __init__(self, spec, path, speed=1.0, **read_options):
        super().__init__(spec)
        from .. import io

        self.rec = io.read(path, **{k: v for k, v in read_options.items() if v is not None})
        self.speed = float(speed)
        if not (self.speed >= 0 and np.isfinite(self.speed)):
            raise UserError(f"{spec}: the speed after @ must be a number >= 0 (0 = as fast as possible)")
        self.conventions = dict(self.rec.conventions)
        n = len(self.rec)
        t = self.rec.t if self.rec.has_time else np.arange(n) / 100.0
        self.t = t - (t[0] if n else 0)
        self.gyro = self.rec.gyro if self.rec.gyro is not None else np.full((n, 3), np.nan)
        self.i = 0
        self.start = None
        self.note = None if self.rec.has_time else f"{path}: no time column; replayed at 100 samples/s"

    def read(self, timeout):
        if self.start is None:
            self.start = time.monotonic()
        n = len(self.t)
        if self.i >= n:
            self.finished = True
            return Batch.empty()
        if self.speed == 0:
            j = min(n, self.i + 5000)
        else:
            now = (time.monotonic() - self.start) * self.speed
            j = int(np.searchsorted(self.t, now, side="right"))
            if j <= self.i:
                wait = (self.t[self.i] - now) / self.speed
                time.sleep(max(0.0, min(timeout, wait)))
                return Batch.empty()
        sl = slice(self.i, j)
        self.i = j
        return Batch(self.t[sl].copy(), self.rec.accel[sl], self.gyro[sl], self.rec.mag[sl])

    def describe(self):
        return f"replay of {self.rec.source} ({len(self.t)} samples, " + \
            ("as fast as possible)" if self.speed == 0 else f"x{self.speed:g})")


def parse_source(spec: str, baud=None, serial_settings=None, read_options=None) -> Source:
    """Open the source ``spec`` (see the module docstring); a bad spec is a one-line UserError."""
    serial_settings = serial_settings or {}
    if spec == "-":
        return StdinSource()
    if spec.startswith("serial:"):
        port, _, b = spec[len("serial:"):].partition("@")
        if not port:
            raise UserError(f"{spec}: give the port, e.g. serial:/dev/ttyACM0@115200 or serial:COM3")
        if b:
            try:
                baud = int(b)
            except ValueError:
                raise UserError(f"{spec}: the baud rate after @ must be a whole number, e.g. @115200") from None
        return SerialSource(spec, port, baud or 115200, **serial_settings)
    m = re.fullmatch(r"(udp|tcp)://\[?([^\]]*?)\]?:(\d+)", spec)
    if m:
        cls = UdpSource if m.group(1) == "udp" else TcpSource
        return cls(spec, m.group(2) or "127.0.0.1", int(m.group(3)))
    if spec.startswith(("udp:", "tcp:")):
        raise UserError(f"{spec}: write udp://HOST:PORT or tcp://HOST:PORT, e.g. udp://127.0.0.1:5005")
    if spec.startswith("mavlink:"):
        from .mavlink import MavlinkSource

        return MavlinkSource(spec, spec[len("mavlink:"):])
    if spec.startswith("replay:"):
        path, at, sp = spec[len("replay:"):].rpartition("@")
        if not at or not re.fullmatch(r"[0-9.]+", sp):
            path, sp = spec[len("replay:"):], "1"
        try:
            speed = float(sp)
        except ValueError:
            raise UserError(f"{spec}: the speed after @ must be a number, e.g. replay:log.csv@4") from None
        return ReplaySource(spec, path, speed, **(read_options or {}))
    raise UserError(f"{spec}: unknown source; use serial:PORT[@BAUD], udp://HOST:PORT, tcp://HOST:PORT, "
                    "mavlink:CONNECTION, - (stdin) or replay:FILE[@SPEED]")
