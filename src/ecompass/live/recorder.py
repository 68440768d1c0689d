"""``--record FILE``: every valid sample appended as it arrives, in a CSV ``ecompass calibrate`` reads.

Rows are whole lines written with one ``os.write`` per flush (at least once
a second), so a crash or a pulled cable leaves a file that ends on a
complete row. The header comments say the units the values are in and the
flags that give ``ecompass calibrate`` the same conventions.
"""
from __future__ import annotations

import os
import time

import numpy as np

from ..errors import UserError

#: Longest time a received sample stays in memory before it is written, seconds.
FLUSH_S = 0.5
COLUMNS = ("t", "ax", "ay", "az", "gx", "gy", "gz", "mx", "my", "mz")


class Recorder:
    """Append samples to a CSV file.

    Parameters
    ----------
    path : str
        The file; an existing file is refused (inputs are never overwritten).
    notes : list of str
        Header comment lines (source, format, units, flags).
    """

    def __init__(self, path: str, notes=()):
        self.path = path
        try:
            self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except FileExistsError:
            raise UserError(f"--record {path}: the file exists; give a new name (a recording is never "
                            "overwritten)") from None
        except OSError as e:
            raise UserError(f"--record {path}: cannot create ({e.strerror})") from None
        self._pending: list[str] = []
        self._last = time.monotonic()
        self.rows = 0
        self._header_notes = list(notes)
        self._header_written = False

    def set_notes(self, notes) -> None:
        """Header comments (taken when the first rows are written)."""
        if not self._header_written:
            self._header_notes = list(notes)

    def add(self, t: np.ndarray, accel: np.ndarray, gyro: np.ndarray, mag: np.ndarray) -> None:
        """Queue rows (``t`` in seconds; accel and mag in the stream's units; gyro rad/s)."""
        if len(t) == 0:
            return
        a = np.column_stack([t, accel, gyro, mag])
        self._pending.extend(",".join("nan" if not np.isfinite(v) else repr(float(v)) for v in row) + "\n"
                             for row in a)
        self.rows += len(a)
        if time.monotonic() - self._last >= FLUSH_S:
            self.flush()

    def flush(self) -> None:
        """Write what is queued (whole lines only)."""
        self._last = time.monotonic()
        if not self._header_written and (self._pending or self._header_notes):
            head = "".join(f"# {n}\n" for n in self._header_notes) + ",".join(COLUMNS) + "\n"
            self._write(head)
            self._header_written = True
        if self._pending:
            text, self._pending = "".join(self._pending), []
            self._write(text)

    def _write(self, text: str) -> None:
        data = text.encode()
        while data:
            n = os.write(self._fd, data)
            data = data[n:]

    def close(self) -> None:
        if self._fd is not None:
            self.flush()
            os.close(self._fd)
            self._fd = None
