"""Readers: every file format ends as one :class:`ecompass.recording.Recording`.

:func:`read` picks the reader by the extension when it names a format
(``.csv``, ``.npy``, ``.ulg``, ``.bag``, ``.mat`` ...: see :data:`READERS`).
Only a file without one (no extension, or a generic ``.txt``, ``.dat``,
``.log``) is sniffed by content: magic bytes (``ULog``, the DataFlash
message header ``0xA3 0x95``, ``#ROSBAG``, MCAP, NumPy, Parquet, MATLAB), a
folder with ``metadata.yaml``, text holding MotionCal ``Raw:`` lines or
DataFlash ``FMT`` lines. Each reader fills ``Recording.conventions`` with
what its format defines, so users pass no flags for them.

:func:`iter_chunks` reads a huge file in pieces (see :mod:`ecompass.io.chunks`).
"""
from __future__ import annotations

import os
import re

from ..errors import UserError
from ..recording import Recording

# extension -> (module, function); modules are imported only when used so the
# heavy field libraries stay optional.
READERS = {
    ".csv": ("text_table", "read_text_table"),
    ".tsv": ("text_table", "read_text_table"),
    ".npy": ("npy", "read_npy"),
    ".parquet": ("parquet", "read_parquet"),
    ".pq": ("parquet", "read_parquet"),
    ".mat": ("matlab", "read_matlab"),
    ".ulg": ("ulog", "read_ulog"),
    ".bin": ("dataflash", "read_dataflash"),
    # ".log" is DataFlash only when the content says so (binary header or text FMT lines).
    ".bag": ("rosbag", "read_rosbag"),
    ".mcap": ("rosbag", "read_rosbag"),
    ".db3": ("rosbag", "read_rosbag"),
}

#: Extensions that do not name a format: the content decides, else a text table.
GENERIC = (".txt", ".dat", ".log", "")
TEXT = ("text_table", "read_text_table")
#: Magic bytes at the start of a file -> reader.
MAGIC = (
    (b"\x93NUMPY", ("npy", "read_npy")),
    (b"PAR1", ("parquet", "read_parquet")),
    (b"MATLAB 5.0 MAT-file", ("matlab", "read_matlab")),
    (b"\x89HDF\r\n\x1a\n", ("matlab", "read_matlab")),
    (b"ULog", ("ulog", "read_ulog")),
    (b"\xa3\x95", ("dataflash", "read_dataflash")),
    (b"#ROSBAG", ("rosbag", "read_rosbag")),
    (b"\x89MCAP", ("rosbag", "read_rosbag")),
)
# Any "Raw:" followed by a number: even a capture of only cut lines goes to the MotionCal
# reader, which then says so.
_MOTIONCAL = re.compile(rb"Raw:\s*[-+]?\d")
_DF_TEXT = re.compile(rb"^FMT, ?\d+, ?\d+, ?FMT", re.M)
SNIFF_BYTES = 1 << 18


def sniff(path: str) -> tuple[str, str] | None:
    """Reader chosen from the file's content, or None when the content does not say.

    Parameters
    ----------
    path : str
        File or folder.
    """
    if os.path.isdir(path):
        if os.path.exists(os.path.join(path, "metadata.yaml")):
            return ("rosbag", "read_rosbag")
        return None
    try:
        with open(path, "rb") as f:
            head = f.read(SNIFF_BYTES)
    except OSError as e:
        raise UserError(f"{path}: cannot read ({e.strerror})") from None
    for magic, reader in MAGIC:
        if head.startswith(magic):
            return reader
    if _MOTIONCAL.search(head):
        return ("motioncal", "read_motioncal")
    if _DF_TEXT.search(head[:8000]):
        return ("dataflash", "read_dataflash")
    return None


#: Full magic bytes that identify a binary format beyond doubt -> (format name, extension to use).
STRONG_MAGIC = (
    (b"ULog\x01\x12\x35", "ulog", "a PX4 ULog", ".ulg"),
    (b"\x93NUMPY", "npy", "a NumPy array", ".npy"),
    (b"PAR1", "parquet", "a Parquet table", ".parquet"),
    (b"MATLAB 5.0 MAT-file", "matlab", "a MATLAB file", ".mat"),
    (b"\x89MCAP", "rosbag", "an MCAP recording", ".mcap"),
    (b"PK\x03\x04", "zip", "a zip archive (an .npz?)", ".npz"),
)


def _check_magic(path: str, ext: str) -> None:
    """Refuse a file whose extension names one format and whose magic bytes name another."""
    try:
        with open(path, "rb") as f:
            head = f.read(32)
    except OSError as e:
        raise UserError(f"{path}: cannot read ({e.strerror})") from None
    mod = READERS[ext][0]
    for magic, kind, what, good_ext in STRONG_MAGIC:
        if head.startswith(magic) and kind != mod:
            if kind == "zip" and mod == "npy":
                return          # the .npy reader says what to do with an .npz
            fix = f"rename it to {good_ext}" if kind != "zip" else "unpack it or save one array with numpy.save"
            raise UserError(f"{path}: the extension {ext} says {mod.replace('_', ' ')}, but the file is {what}; "
                            f"{fix}")


def choose(path: str) -> tuple[str, str]:
    """``(module, function)`` of the reader for ``path``: the extension if it names a format, else the content.

    Parameters
    ----------
    path : str
        File or folder.
    """
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    ext = os.path.splitext(path)[1].lower()
    if ext in READERS and not os.path.isdir(path):
        _check_magic(path, ext)
        return READERS[ext]
    found = sniff(path)
    if found is None and os.path.isdir(path):
        raise UserError(f"{path}: is a folder without metadata.yaml (not a rosbag2 recording); give a data file")
    if found is not None:
        return found
    return READERS.get(ext, TEXT)


def read(path: str, **options) -> Recording:
    """Read any supported file.

    Parameters
    ----------
    path : str
        File (or rosbag2 folder).
    **options
        Reader options (``instance``, ``imu_topic``, ``mag_topic`` ...);
        readers ignore those that do not apply to them.
    """
    import importlib

    from .time_units import resolve

    given = options.pop("time_units", None)
    mod_name, fn_name = choose(path)
    mod = importlib.import_module(f"{__name__}.{mod_name}")
    return resolve(getattr(mod, fn_name)(path, **options), given)


def iter_chunks(path: str, rows: int = 1_000_000, **options):
    """Read ``path`` as :class:`Recording` chunks of at most ``rows`` rows; see :mod:`ecompass.io.chunks`."""
    from .chunks import iter_chunks as _iter

    return _iter(path, rows, **options)
