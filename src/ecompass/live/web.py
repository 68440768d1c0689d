"""The browser view: the standard library's HTTP server, server-sent events, every asset in the package.

Served on 127.0.0.1 by default; with ``--bind`` to any other address every
request must carry a random access token (in the URL printed at start).
The page loads only from this server (``static/`` and plotly.min.js from
the installed plotly package), so it works with no network. Updates are
pushed as server-sent events: a ``status`` event after every refit (with
the 3-D figure) and a ``health`` event twice a second. Save writes ``-o``
atomically; Send sends the calibration to the device (a click is the
user's consent, as ``--send`` is on the command line).
"""
from __future__ import annotations

import ipaddress
import json
import queue
import secrets
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import parse_qs, urlparse

import numpy as np

from ..errors import UserError
from . import sendback
from .engine import LEVELS
from .motioncal import LIMITS
from .session import write_calibration

HEALTH_PERIOD_S = 0.5
STATIC = {"/": ("live.html", "text/html; charset=utf-8"), "/live.js": ("live.js", "text/javascript"),
          "/live.css": ("live.css", "text/css")}


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


def _num(v):
    return None if v is None or not np.isfinite(v) else float(v)


def status_message(st, target: str) -> dict:
    """What the page shows after a refit (JSON-ready)."""
    from ..figures.live import live_sphere_figure
    from ..figures.plotly_json import to_plotly

    off, mat, rad = st.sphere
    fig = None
    if len(st.raw):
        fig = to_plotly(live_sphere_figure(st.raw, off, mat, rad if np.isfinite(rad) else 0.5, st.run is not None),
                        height=520)
    mc = st.motioncal or {}
    return {"refit": st.refit, "kept": st.kept, "fit_ms": _num(st.fit_seconds * 1e3),
            "heading_error_deg": _num(st.heading_error_deg), "heading_error_level_deg": _num(st.heading_error_level_deg),
            "level": st.level, "target": target, "progress": st.progress, "levels": LEVELS,
            "motioncal": {k: _num(mc.get(k)) for k in LIMITS}, "limits": LIMITS,
            "passes_motioncal": bool(mc.get("passes", False)),
            "model": None if st.run is None else st.run.calibration.model,
            "motions": [m["text"] for m in st.motions], "refused": list(st.refused),
            "can_save": st.run is not None, "figure": fig}


class WebView:
    """Serve the live page for ``session``.

    Parameters
    ----------
    session : ecompass.live.session.Session
    bind : str
        Address to listen on (127.0.0.1 by default).
    port : int
        TCP port (0 = any free one).
    output : str or None
        Where Save writes (``-o``).
    allow_send : bool
        Whether the Send button works.
    """

    def __init__(self, session, bind="127.0.0.1", port=8765, output=None, allow_send=True, autopilot=None,
                 target="good"):
        self.session = session
        self.output = output
        self.allow_send = allow_send
        self.autopilot = autopilot
        self.target = target
        self.loopback = _is_loopback(bind)
        self.token = None if self.loopback else secrets.token_urlsafe(16)
        self._clients: list[queue.Queue] = []
        self._lock = threading.Lock()
        self._last_status = None
        self._stop = threading.Event()
        view = self

        class Handler(_Handler):
            pass

        Handler.view = view
        try:
            self.server = ThreadingHTTPServer((bind, port), Handler)
        except OSError as e:
            raise UserError(f"--web {port}: cannot listen on {bind}:{port} ({e.strerror}); give another port") from None
        self.server.daemon_threads = True
        self.port = self.server.server_address[1]
        host = bind if ":" not in bind else f"[{bind}]"
        self.url = f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")
        self._threads = []

    # ------------------------------------------------------------ lifecycle
    def start(self) -> None:
        t = threading.Thread(target=self.server.serve_forever, name="ecompass-live-web", daemon=True)
        t.start()
        h = threading.Thread(target=self._health_loop, name="ecompass-live-health", daemon=True)
        h.start()
        self._threads = [t, h]
        self._attach()

    def _attach(self):
        # The engine exists once the stream's format is known; attach to it then.
        def wait():
            while not self._stop.is_set():
                if self.session.engine is not None:
                    self.session.engine.on_status(self._on_status)
                    if self.session.engine.status.refit:
                        self._on_status(self.session.engine.status)
                    return
                self._stop.wait(0.05)

        t = threading.Thread(target=wait, daemon=True)
        t.start()
        self._threads.append(t)

    def stop(self) -> None:
        self._stop.set()
        with self._lock:
            for q in self._clients:
                q.put(None)
        self.server.shutdown()
        self.server.server_close()
        for t in self._threads:
            t.join(timeout=5)

    # -------------------------------------------------------------- events
    def _publish(self, event: str, payload: dict) -> None:
        msg = f"event: {event}\ndata: {json.dumps(payload, separators=(',', ':'))}\n\n".encode()
        with self._lock:
            for q in self._clients:
                q.put(msg)

    def _on_status(self, st) -> None:
        self._last_status = status_message(st, self.target)
        self._publish("status", self._last_status)

    def _health_loop(self):
        while not self._stop.wait(HEALTH_PERIOD_S):
            self._publish("health", self.session.health())

    def subscribe(self) -> queue.Queue:
        q: queue.Queue = queue.Queue()
        with self._lock:
            self._clients.append(q)
        if self._last_status is not None:
            q.put(f"event: status\ndata: {json.dumps(self._last_status, separators=(',', ':'))}\n\n".encode())
        q.put(f"event: health\ndata: {json.dumps(self.session.health())}\n\n".encode())
        return q

    def unsubscribe(self, q) -> None:
        with self._lock:
            if q in self._clients:
                self._clients.remove(q)

    # ------------------------------------------------------------- actions
    def save(self) -> dict:
        if not self.output:
            return {"ok": False, "message": "no file to save to: start ecompass live with -o CAL.json"}
        st = self.session.engine.status if self.session.engine else None
        try:
            return {"ok": True, "message": write_calibration(st, self.output)}
        except UserError as e:
            return {"ok": False, "message": str(e)}

    def send(self) -> dict:
        st = self.session.engine.status if self.session.engine else None
        if st is None or st.run is None:
            return {"ok": False, "message": "no calibration to send yet"}
        if not self.allow_send:
            return {"ok": False, "message": "sending is switched off"}
        try:
            lines = sendback.send(self.session.source, st.calibration, self.autopilot)
        except UserError as e:
            return {"ok": False, "message": str(e)}
        return {"ok": not any(ln.startswith("error") for ln in lines), "message": "\n".join(lines)}


class _Handler(BaseHTTPRequestHandler):
    view: WebView = None
    server_version = "ecompass-live"

    def log_message(self, *args):     # the terminal view owns the terminal
        pass

    def _authorised(self, query) -> bool:
        tok = self.view.token
        if tok is None:
            return True
        got = query.get("token", [None])[0] or self.headers.get("X-Ecompass-Token")
        return got is not None and secrets.compare_digest(got, tok)

    def _send(self, code, body: bytes, ctype: str, extra=()):
        self.send_response(code)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("Content-Security-Policy", "default-src 'self'; style-src 'self' 'unsafe-inline'; "
                                                    "script-src 'self' 'unsafe-eval'; img-src 'self' data:")
        for k, v in extra:
            self.send_header(k, v)
        self.end_headers()
        self.wfile.write(body)

    def do_GET(self):
        u = urlparse(self.path)
        q = parse_qs(u.query)
        if not self._authorised(q):
            return self._send(403, b"access token missing or wrong: use the URL ecompass live printed\n",
                              "text/plain")
        if u.path in STATIC:
            name, ctype = STATIC[u.path]
            body = resources.files("ecompass.live").joinpath("static", name).read_bytes()
            return self._send(200, body, ctype)
        if u.path == "/plotly.min.js":
            from ..figures.assets import plotly_js_path

            try:
                body = plotly_js_path().read_bytes()
            except UserError as e:
                return self._send(500, str(e).encode(), "text/plain")
            return self._send(200, body, "text/javascript")
        if u.path == "/events":
            return self._events()
        if u.path == "/favicon.ico":
            return self._send(204, b"", "image/x-icon")
        return self._send(404, b"not found\n", "text/plain")

    def do_POST(self):
        u = urlparse(self.path)
        if not self._authorised(parse_qs(u.query)):
            return self._send(403, b"access token missing or wrong\n", "text/plain")
        n = int(self.headers.get("Content-Length") or 0)
        if n:
            self.rfile.read(n)
        if u.path == "/save":
            out = self.view.save()
        elif u.path == "/send":
            out = self.view.send()
        else:
            return self._send(404, b"not found\n", "text/plain")
        return self._send(200, json.dumps(out).encode(), "application/json")

    def _events(self):
        self.send_response(200)
        self.send_header("Content-Type", "text/event-stream")
        self.send_header("Cache-Control", "no-store")
        self.send_header("Connection", "keep-alive")
        self.end_headers()
        q = self.view.subscribe()
        try:
            while True:
                try:
                    msg = q.get(timeout=15)
                except queue.Empty:
                    msg = b": keep-alive\n\n"
                if msg is None:
                    break
                self.wfile.write(msg)
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError):
            pass
        finally:
            self.view.unsubscribe(q)
