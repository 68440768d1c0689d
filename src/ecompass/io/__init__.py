"""Readers: every file format ends as one :class:`ecompass.recording.Recording`.

:func:`read` picks the reader by content first (magic bytes: ``ULog``,
the DataFlash message header ``0xA3 0x95``, ``#ROSBAG``, MCAP, a folder
with ``metadata.yaml``, text holding MotionCal ``Raw:`` lines), then by
extension. Each reader fills ``Recording.conventions`` with what its
format defines, so users pass no flags for them.
"""
from __future__ import annotations

import os
import re

from ..errors import UserError
from ..recording import Recording

# extension -> (module, function); modules are imported only when used so the
# heavy field libraries stay optional.
READERS = {
    ".csv": ("table", "read_text_table"),
    ".tsv": ("table", "read_text_table"),
    ".txt": ("table", "read_text_table"),
    ".dat": ("table", "read_text_table"),
    ".npy": ("table", "read_npy"),
    ".parquet": ("table", "read_parquet"),
    ".pq": ("table", "read_parquet"),
    ".ulg": ("ulog", "read_ulog"),
    ".bin": ("dataflash", "read_dataflash"),
    # ".log" is DataFlash only when the content says so (binary header or text FMT lines).
    ".bag": ("rosbag", "read_rosbag"),
    ".mcap": ("rosbag", "read_rosbag"),
    ".db3": ("rosbag", "read_rosbag"),
}

#: Magic bytes at the start of a file -> reader.
MAGIC = (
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
    if not os.path.exists(path):
        raise UserError(f"{path}: no such file")
    ext = os.path.splitext(path)[1].lower()
    found = sniff(path)
    if found is None and os.path.isdir(path):
        raise UserError(f"{path}: is a folder without metadata.yaml (not a rosbag2 recording); give a data file")
    mod_name, fn_name = found or READERS.get(ext, ("table", "read_text_table"))
    import importlib

    mod = importlib.import_module(f"{__name__}.{mod_name}")
    fn = getattr(mod, fn_name)
    if mod_name == "table":
        return fn(path)
    return fn(path, **options)
