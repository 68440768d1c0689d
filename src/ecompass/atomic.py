"""Output that never destroys anything: atomic files, special files in place, stdout.

A regular file (new, or existing and replaced) is written to a temporary file
in the target's own folder and renamed over it only once it is complete, so a
crash or a full disk leaves the old file (or none) and never a partial one.
A symlink to a regular file is followed: its target is replaced and the link
kept. A special file that exists (a FIFO, a character device, a symlink such
as ``/dev/stdout`` to ``/proc/self/fd/1``) is opened and written in place,
never renamed over: renaming would put a regular file where the device node
was. ``-`` is stdout.

Every failure is a one-line :class:`~ecompass.errors.UserError` naming the
path and what to do. Streaming writers use :func:`open_output`.
"""
from __future__ import annotations

import contextlib
import errno
import os
import stat
import sys

from .errors import UserError


def write_bytes(path: str, data: bytes, inputs: tuple = ()) -> None:
    """Write binary ``data`` to ``path`` atomically (``-`` is stdout's binary stream).

    Parameters
    ----------
    path : str
        Output path or ``"-"``.
    data : bytes
        Content.
    inputs : tuple of str
        Input paths; writing over any of them is refused.
    """
    with open_output(path, binary=True, inputs=inputs) as f:
        f.write(data)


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
    with open_output(path, binary=False, inputs=inputs) as f:
        f.write(text)


def check_output(path: str, inputs: tuple = ()) -> None:
    """Refuse an output path that cannot be written, before any work is done.

    Checks that ``path`` is not one of ``inputs``, is not a folder, and that
    its folder exists and is writable (for a new or regular file). Call it
    when the options are read, so a long run is not lost at the end.

    Parameters
    ----------
    path : str
        Output path or ``"-"`` (always accepted).
    inputs : tuple of str
        Input paths.
    """
    if not path or path == "-":
        return
    _refuse_inputs(path, inputs)
    real, special = _resolve(path)
    if special:
        return
    folder = _folder(real)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise UserError(f"{path}: cannot create a file in folder {folder} (permission denied); "
                        "choose another -o")


@contextlib.contextmanager
def open_output(path: str, binary: bool = False, inputs: tuple = ()):
    """A file object for ``path`` that is committed only if the block completes.

    Parameters
    ----------
    path : str
        Output path, or ``"-"`` for stdout.
    binary : bool
        Bytes (``True``) or text with ``"\\n"`` line ends (``False``).
    inputs : tuple of str
        Input paths; writing over any of them is refused.

    Yields
    ------
    file object
        Write to it; on an exception in the block the temporary file is
        removed and the target is left as it was.
    """
    if path == "-":
        with _stdout_errors():
            sys.stdout.flush()
            f = sys.stdout.buffer if binary else sys.stdout
            yield f
            f.flush()
        return
    _refuse_inputs(path, inputs)
    real, special = _resolve(path)
    if special:
        yield from _write_in_place(path, binary)
        return
    folder = _folder(real)
    try:
        import tempfile           # here: the command line's start-up does not pay for it

        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(real) + ".", suffix=".tmp", dir=folder)
    except OSError as e:
        raise UserError(f"{path}: cannot create a file in folder {folder} ({_why(e)}); "
                        "choose another -o") from None
    try:
        _set_mode(fd, real)
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"newline": "", "encoding": "utf-8"})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, real)
    except OSError as e:
        _unlink(tmp)
        raise UserError(f"{path}: cannot write ({_why(e)}); nothing was written; "
                        "check the free space, the path and the permissions") from None
    except BaseException:
        _unlink(tmp)
        raise


def _write_in_place(path: str, binary: bool):
    try:
        # O_WRONLY without O_CREAT/O_TRUNC: a device or FIFO is written as it is.
        fd = os.open(path, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise UserError(f"{path}: cannot open for writing ({_why(e)}); choose another -o") from None
    try:
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"newline": "", "encoding": "utf-8"})) as f:
            yield f
            f.flush()
    except OSError as e:
        raise UserError(f"{path}: cannot write ({_why(e)}); the output is incomplete") from None


@contextlib.contextmanager
def _stdout_errors():
    try:
        yield
    except BrokenPipeError:
        detach_stdout()
        raise
    except OSError as e:
        detach_stdout()
        raise UserError(f"standard output: cannot write ({_why(e)}); the output is incomplete; "
                        "write to a file with -o instead") from None


def detach_stdout() -> None:
    """Point file descriptor 1 at ``/dev/null`` after a failed write to stdout."""
    # The interpreter flushes stdout again at exit; point fd 1 at /dev/null so that
    # flush cannot fail a second time with a traceback ("Exception ignored ...").
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass


def _folder(path: str) -> str:
    return os.path.dirname(path) or "."


def _resolve(path: str) -> tuple[str, bool]:
    """The path to replace and whether it is an existing special file (written in place)."""
    # os.path, not pathlib: pathlib imports urllib and ipaddress (7 ms of a small command's start-up).
    target = path.rstrip(os.sep) or path      # "out.csv/" names out.csv, as pathlib read it
    try:
        st = os.stat(target)  # follows symlinks
    except FileNotFoundError:
        st = None
    except OSError as e:
        raise UserError(f"{path}: cannot use as output ({_why(e)}); choose another -o") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise UserError(f"{path}: is a folder; give a file name for the output")
        if not stat.S_ISREG(st.st_mode):
            return target, True
    try:
        # A symlink to a regular file (or a dangling one): replace what it points to, keep the link.
        real = os.path.realpath(target) if os.path.islink(target) else target
    except OSError:
        real = target
    folder = _folder(real)
    if not os.path.isdir(folder):
        raise UserError(f"{path}: folder {folder} does not exist; create it or choose another -o")
    return real, False


def _refuse_inputs(path: str, inputs: tuple) -> None:
    for p in inputs:
        if not p or p == "-":
            continue
        try:
            same = os.path.samefile(path, p)
        except OSError:
            same = False
        if same:
            raise UserError(f"{path}: refusing to overwrite the input file {p}; choose another -o")


def _set_mode(fd: int, real: str) -> None:
    # mkstemp makes 0600; keep an existing file's mode, else the usual 0666 less umask.
    try:
        mode = stat.S_IMODE(os.stat(real).st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        mode = 0o666 & ~umask
    try:
        os.fchmod(fd, mode)
    except OSError:
        pass


def _why(e: OSError) -> str:
    if e.errno == errno.ENOSPC:
        return "no space left on the device"
    return (e.strerror or str(e)).lower()


def _unlink(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except OSError:
        pass
