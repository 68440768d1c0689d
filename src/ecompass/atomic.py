"""Atomic output: write a temporary file beside the target, then rename."""
from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

from .errors import UserError


def write_bytes(path: str, data: bytes, inputs: tuple = ()) -> None:
    """Write binary ``data`` to ``path`` atomically (``-`` is stdout's binary stream)."""
    if path == "-":
        sys.stdout.flush()
        sys.stdout.buffer.write(data)
        sys.stdout.buffer.flush()
        return
    _write(path, data, "wb", inputs)


def write_text(path: str, text: str, inputs: tuple = ()) -> None:
    """Write ``text`` to ``path`` atomically, or to stdout when ``path`` is ``-``.

    Parameters
    ----------
    path : str
        Output path or ``"-"``.
    text : str
        Content.
    inputs : tuple of str
        Input paths; writing over any of them is refused.
    """
    if path == "-":
        sys.stdout.write(text)
        sys.stdout.flush()
        return
    _write(path, text, "w", inputs)


def _write(path: str, data, mode: str, inputs: tuple) -> None:
    target = Path(path)
    for p in inputs:
        try:
            if p and target.exists() and Path(p).exists() and target.resolve() == Path(p).resolve():
                raise UserError(f"{path}: refusing to overwrite the input file; choose another -o")
        except OSError:
            pass
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise UserError(f"{path}: folder {folder} does not exist; create it or choose another -o")
    fd, tmp = tempfile.mkstemp(prefix="." + target.name + ".", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, mode, **({"newline": ""} if mode == "w" else {})) as f:
            f.write(data)
        os.replace(tmp, target)
    except OSError as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise UserError(f"{path}: cannot write ({e.strerror}); check the path and permissions") from None
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
