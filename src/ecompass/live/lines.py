"""Split a byte stream into text lines, whatever the line ending (CR, LF or CRLF)."""
from __future__ import annotations

import re

_SPLIT = re.compile(rb"\r\n|\r|\n")
#: A "line" longer than this without an ending is garbage (a wrong baud rate, binary data).
MAX_LINE = 4096


class LineSplitter:
    """Feed bytes, get complete lines.

    A CR at the very end of a chunk is held back until the next byte shows
    whether it starts a CRLF, so CRLF split across reads is one ending.

    Attributes
    ----------
    overlong : int
        Byte runs dropped because they exceeded :data:`MAX_LINE` without an ending.
    """

    def __init__(self):
        self._rest = b""
        self.overlong = 0

    def feed(self, data: bytes) -> list[str]:
        """Add ``data`` (bytes); return the lines it completes (decoded as latin-1, NULs removed)."""
        buf = self._rest + data
        hold = b""
        if buf.endswith(b"\r"):
            buf, hold = buf[:-1], b"\r"
        parts = _SPLIT.split(buf)
        self._rest = parts.pop() + hold
        if len(self._rest) > MAX_LINE:
            self._rest = b""
            self.overlong += 1
        return [p.replace(b"\x00", b"").decode("latin-1") for p in parts]

    def flush(self) -> list[str]:
        """The unterminated rest (at the end of a stream), as a line if any."""
        rest, self._rest = self._rest.rstrip(b"\r"), b""
        return [rest.decode("latin-1")] if rest.strip() else []
