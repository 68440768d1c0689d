"""Which files a fleet run reads: folders searched recursively, globs expanded, by format."""
from __future__ import annotations

import glob
import os

from ..errors import UserError

#: Extensions of the formats ecompass reads (a ``.log`` is kept when its content is DataFlash).
EXTENSIONS = (".ulg", ".bin", ".log", ".bag", ".mcap", ".db3", ".csv", ".tsv", ".txt", ".npy", ".parquet")
LOG_EXTENSIONS = (".ulg", ".bin", ".log", ".bag", ".mcap")


def find_logs(paths, all_formats: bool = False) -> list:
    """Log files under ``paths`` (files, folders searched recursively, or globs), sorted, unique.

    Parameters
    ----------
    paths : list of str
    all_formats : bool
        Also take tables (CSV, ``.npy``, Parquet); by default only flight logs
        (ULog, DataFlash, ROS bags).
    """
    exts = EXTENSIONS if all_formats else LOG_EXTENSIONS
    out = set()
    for p in paths:
        hits = sorted(glob.glob(p, recursive=True)) if glob.has_magic(p) else [p]
        if not hits:
            raise UserError(f"{p}: no file matches; give folders, files or globs of logs")
        for h in hits:
            if os.path.isdir(h):
                if os.path.exists(os.path.join(h, "metadata.yaml")):
                    out.add(os.path.abspath(h))          # a rosbag2 folder is one log
                    continue
                for root, dirs, files in os.walk(h):
                    dirs[:] = sorted(d for d in dirs if not d.startswith("."))
                    for f in files:
                        if f.lower().endswith(exts) and not f.startswith("."):
                            out.add(os.path.abspath(os.path.join(root, f)))
            elif os.path.exists(h):
                out.add(os.path.abspath(h))
            else:
                raise UserError(f"{h}: no such file or folder")
    return sorted(out)


def biggest_first(paths) -> list:
    """``paths`` ordered by size on disk, biggest first (a rosbag2 folder counts its files), ties by name.

    A log's check takes time roughly in proportion to its size (correlation 0.74 over the bench's generated
    fleet), so the engine submits the biggest logs first: the last tasks of a run are then the small ones, and
    no worker is left checking one big log while the others have nothing to do. A file that cannot be
    sized counts as empty (its task says why it cannot be read).

    Parameters
    ----------
    paths : list of str
        Files or rosbag2 folders, as :func:`find_logs` returns them.
    """
    def size(p: str) -> int:
        try:
            if os.path.isdir(p):
                return sum(os.path.getsize(os.path.join(root, f)) for root, _, files in os.walk(p) for f in files)
            return os.path.getsize(p)
        except OSError:
            return 0

    return sorted(paths, key=lambda p: (-size(p), p))
