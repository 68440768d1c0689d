"""Readers: every file format ends as one :class:`ecompass.recording.Recording`.

:func:`read` picks the reader by extension, then by content. Each reader
fills ``Recording.conventions`` with what its format defines, so users pass
no flags for them.
"""
from __future__ import annotations

import os

from ..errors import UserError
from ..recording import Recording
from . import table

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
}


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
    mod_name, fn_name = READERS.get(ext, ("table", "read_text_table"))
    import importlib

    mod = importlib.import_module(f"{__name__}.{mod_name}")
    fn = getattr(mod, fn_name)
    if mod_name == "table":
        if os.path.isdir(path):
            raise UserError(f"{path}: is a folder; give a data file")
        return fn(path)
    return fn(path, **options)
