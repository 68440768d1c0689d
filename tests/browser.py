"""Real headless Chromium for the tests (Debian's ``chromium``, driven by playwright).

No browser is downloaded: playwright's Python package drives the system's
``/usr/bin/chromium`` (``make test`` installs it when missing). Each page
gets a fresh profile. Requests are allowed only to ``file:``, ``data:`` and
``blob:`` URLs and to the hosts given (for a local server, 127.0.0.1); every
other request is aborted and recorded, so a test can assert that a page
needs no network.

Usage::

    from browser import open_page

    with open_page(path_or_url) as b:
        b.page.wait_for_selector("body[data-rendered]")
        assert b.console_errors == [] and b.external_requests == []
        b.screenshot("report-demo")          # build/test-artifacts/report-demo.png
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from urllib.parse import urlparse

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: Screenshots kept by the tests.
ARTIFACTS = ROOT / "build" / "test-artifacts"
CHROMIUM = os.environ.get("ECOMPASS_CHROMIUM", "/usr/bin/chromium")
#: Flags for a quiet, offline, throw-away browser (playwright adds --headless and --user-data-dir).
FLAGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--disable-default-apps", "--disable-extensions"]


def chromium_path() -> str:
    """The system Chromium; skips the test when it (or playwright) is missing."""
    if not os.access(CHROMIUM, os.X_OK):
        pytest.skip(f"{CHROMIUM} not found: install Debian's chromium (make test does it as root)")
    pytest.importorskip("playwright.sync_api")
    return CHROMIUM


class BrowserPage:
    """A page in a fresh headless Chromium, with what it logged and requested.

    Attributes
    ----------
    page : playwright.sync_api.Page
    console_errors : list of str
        Console messages of type ``error`` and uncaught page errors.
    console : list of (str, str)
        Every console message as ``(type, text)``.
    external_requests : list of str
        Requested URLs that were blocked (not file/data/blob, not an allowed host).
    """

    def __init__(self, page):
        self.page = page
        self.console_errors: list = []
        self.console: list = []
        self.external_requests: list = []

    def screenshot(self, name: str, full_page: bool = True) -> Path:
        """Save a PNG under build/test-artifacts/ and return its path."""
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        path = ARTIFACTS / f"{name}.png"
        self.page.screenshot(path=str(path), full_page=full_page)
        return path


@contextlib.contextmanager
def open_page(target, allow_hosts=("127.0.0.1", "localhost"), width: int = 1200, height: int = 900,
              timeout_ms: int = 60000):
    """Open ``target`` (a file path or URL) in a fresh headless Chromium; yields a :class:`BrowserPage`.

    The browser is closed (and its profile deleted) on exit.
    """
    from playwright.sync_api import sync_playwright

    exe = chromium_path()
    url = target if "://" in str(target) else Path(target).resolve().as_uri()
    allowed = set(allow_hosts)
    with tempfile.TemporaryDirectory(prefix="ecompass-chromium-") as profile, sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            profile, executable_path=exe, headless=True, args=FLAGS, viewport={"width": width, "height": height},
            service_workers="block")
        try:
            ctx.set_default_timeout(timeout_ms)
            page = ctx.pages[0] if ctx.pages else ctx.new_page()
            b = BrowserPage(page)

            def on_console(msg):
                b.console.append((msg.type, msg.text))
                if msg.type == "error":
                    b.console_errors.append(msg.text)

            def route(r):
                u = urlparse(r.request.url)
                if u.scheme in ("file", "data", "blob") or u.hostname in allowed:
                    r.continue_()
                else:
                    b.external_requests.append(r.request.url)
                    r.abort("internetdisconnected")

            page.on("console", on_console)
            page.on("pageerror", lambda e: b.console_errors.append(f"page error: {e}"))
            ctx.route("**/*", route)
            page.goto(url)
            yield b
        finally:
            ctx.close()
