"""Calibrate a log of any length: one pass over its chunks, in bounded memory.

``ecompass calibrate`` on a whole file holds about 200 bytes a sample in the
fit and its checks, too much for a log of 10^8 samples. Here the file is
read once, chunk by chunk (:func:`ecompass.io.iter_chunks`), and two things
are kept:

- the **algebraic stage over every sample**: each chunk's finite rows are
  added to the scatter matrix of the reweighted quadric fit
  (:class:`ecompass.fit.robust.AlgebraicStream`), in the file's units and
  axes (a constant map from the normalised ones, applied to the result);
- a **bounded, evenly thinned set** of at most :data:`KEEP_ROWS` rows:
  blocks of :data:`BLOCK_ROWS` consecutive rows, one block in every
  ``2^k`` (``k`` grows as the file goes on). Consecutive rows within a
  block keep what the gyro checks need (heading change against rotation
  over 0.2 s windows).

The thinned set then goes through exactly the whole-file path
(:func:`ecompass.pipeline.normalise_for_calibration`, then
:func:`ecompass.pipeline.calibrate`): the conventions are detected on it
(so on samples from the whole log, not on its first chunk), and the
mixed-units and plausibility checks, the step detection, the geometric fit
on its time-thinned 4000 samples, the model choice and the quality checks
(field ratio, ``|m|`` spread, dip) run on it. Only the geometric stage's
start comes from every sample (when no step change splits the log). A
file of at most :data:`KEEP_ROWS` rows is kept whole, and the result is
then byte-for-byte the whole-file result. The calibration file records the
thinning under ``quality.chunked``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import io
from .errors import UserError
from .recording import Recording

#: Rows per chunk read (as ``ecompass heading``'s stream): about 80 MB of float64.
CHUNK_ROWS = 1_000_000
#: Rows kept for the fit and its checks: about 40 MB as read, some 100 MB in the fit.
KEEP_ROWS = 1 << 19
#: Most consecutive rows kept together (a 0.2 s gyro window up to about 600 Hz); fewer when few rows are
#: kept, so that the fit's 4000 samples still come from about as many blocks spread over the log.
BLOCK_ROWS = 128
#: Files of a format that streams (text tables, ``.npy``, Parquet) above this size are read in chunks.
STREAM_BYTES = 256 << 20


@dataclass
class Thinned:
    """A file read in chunks: the rows kept and the algebraic stage over all of them.

    Attributes
    ----------
    rec : Recording
        The rows kept, in file order (the whole file when ``every == 1``).
    rows : numpy.ndarray of int
        Their 0-based row numbers in the file.
    total : int
        Rows in the file.
    every : int
        One block of :data:`BLOCK_ROWS` rows kept in every ``every``.
    chunks : int
        Chunks read.
    algebraic : ecompass.fit.robust.AlgebraicStream
        The algebraic stage over every finite row, in the file's units and axes.
    block : int
        Rows per kept block.
    """

    rec: Recording
    rows: np.ndarray
    total: int
    every: int
    chunks: int
    algebraic: object
    block: int = 1
    warnings: list = field(default_factory=list)


def wants_chunks(path: str, chunk_rows: int | None) -> bool:
    """Whether ``ecompass calibrate`` reads ``path`` in chunks.

    Parameters
    ----------
    path : str
        Data file.
    chunk_rows : int, optional
        ``--chunk-rows``: 0 never, a positive number always, None (default)
        for a file of a streamed format over :data:`STREAM_BYTES`.
    """
    if chunk_rows is not None:
        if chunk_rows < 0:
            raise UserError(f"--chunk-rows {chunk_rows}: give a positive number of rows, or 0 for the whole file")
        return chunk_rows > 0
    from .io.chunks import size_of

    size = size_of(path)
    return size is not None and size > STREAM_BYTES and io.choose(path)[0] in ("text_table", "npy", "parquet")


def block_rows(keep: int) -> int:
    """Consecutive rows kept together when at most ``keep`` rows are kept."""
    return int(min(BLOCK_ROWS, max(1, keep // 4096)))


def read_thinned(path: str, rows: int = CHUNK_ROWS, keep: int = KEEP_ROWS, block: int | None = None,
                 **reader_options) -> Thinned:
    """Read ``path`` once in chunks, keeping a bounded thinned set and the algebraic stage over every row.

    Parameters
    ----------
    path : str
        Data file (any format :func:`ecompass.io.iter_chunks` takes).
    rows : int
        Rows per chunk.
    keep : int
        Most rows kept (at least ``block``).
    block : int, optional
        Consecutive rows kept together (default :func:`block_rows`).
    **reader_options
        As for :func:`ecompass.io.read`.

    Returns
    -------
    Thinned
    """
    from .fit.robust import AlgebraicStream

    block = block_rows(keep) if block is None else int(block)
    keep = max(int(keep), block)
    stream = AlgebraicStream()
    parts, kept, every, meta, total, chunks = [], 0, 1, None, 0, 0
    for rec in io.iter_chunks(path, rows=rows, **reader_options):
        if meta is None:
            meta = rec
        r = rec.info["row_offset"] + np.arange(len(rec))
        with np.errstate(invalid="ignore", over="ignore"):
            ok = (np.all(np.isfinite(rec.accel), axis=1) & np.all(np.isfinite(rec.mag), axis=1)
                  & np.any(rec.mag != 0, axis=1) & np.any(rec.accel != 0, axis=1))
        stream.add(rec.mag[ok])
        sel = (r // block) % every == 0
        while kept + int(np.count_nonzero(sel)) > keep:
            # Twice as sparse, before this chunk's rows are copied: of the blocks kept so far, those of
            # the new stride stay.
            every *= 2
            parts = [tuple(None if a is None else a[(p[0] // block) % every == 0] for a in p) for p in parts]
            kept = sum(len(p[0]) for p in parts)
            sel = (r // block) % every == 0
        parts.append((r[sel], rec.t[sel], rec.accel[sel], rec.mag[sel], None if rec.gyro is None else rec.gyro[sel]))
        kept += int(np.count_nonzero(sel))
        total += len(rec)
        chunks += 1
        del rec, ok, sel, r
    if meta is None:
        raise UserError(f"{path}: no data rows")

    def cat(i):
        return None if parts[0][i] is None else np.concatenate([p[i] for p in parts])

    out = Recording(cat(1), cat(2), cat(3), cat(4), meta.source, meta.format, dict(meta.conventions),
                    dict(meta.info), meta.has_time, meta.imu)
    # As io.chunks.concat: the kept rows of a file kept whole are exactly io.read's.
    out.info["rows"] = len(out)
    out.info.pop("row_offset", None)
    out.info.pop("chunk", None)
    return Thinned(out, cat(0), total, every, chunks, stream, block)


def load(path: str, chunk_rows: int | None = None, inclination_deg: float | None = None, keep: int = KEEP_ROWS,
         block: int | None = None, **options):
    """:func:`ecompass.pipeline.load_for_calibration`, chunk by chunk when :func:`wants_chunks` says so.

    Parameters
    ----------
    path : str
        Data file.
    chunk_rows : int, optional
        As for :func:`wants_chunks` (a positive number is also the chunk size).
    inclination_deg : float, optional
        Expected inclination, degrees, positive down.
    keep, block : int
        Most rows kept, and consecutive rows kept together (:func:`read_thinned`).
    **options
        Convention and reader options the user gave (``None`` = not given).

    Returns
    -------
    norm : Normalised
        The rows kept, normalised.
    rec : Recording
        The rows kept, as read.
    thinned : Thinned or None
        None when the whole file was read at once.
    """
    from . import pipeline

    if not wants_chunks(path, chunk_rows):
        norm, rec = pipeline.load_for_calibration(path, inclination_deg=inclination_deg, **options)
        return norm, rec, None
    conv, rd = pipeline.split_options(options)
    th = read_thinned(path, rows=chunk_rows or CHUNK_ROWS, keep=keep, block=block, **rd)
    try:
        norm = pipeline.normalise_for_calibration(th.rec, inclination_deg, conv, rd)
    except UserError as e:
        if th.every == 1:
            raise
        raise UserError(f"{e} (checked on the {len(th.rec)} rows kept of {th.total}: {_kept_words(th)})") from None
    norm.messages[:0] = [f"{path}: {w}" for w in th.rec.info.get("warnings", [])]
    if th.every > 1:
        norm.messages.append(f"read {th.total} rows in {th.chunks} chunks: the algebraic start saw every row; "
                             f"conventions, checks and fit ran on {len(th.rec)} rows kept ({_kept_words(th)})")
    return norm, th.rec, th


def _kept_words(th: Thinned) -> str:
    return f"one block of {th.block} consecutive rows in every {th.every}, evenly over the file"


def algebraic_start(th: Thinned | None, norm):
    """``model -> (offset, M)`` of the streamed algebraic stage in ``norm``'s axes and Gauss, or None.

    None when the whole file is in ``norm`` (the fit then runs its own
    algebraic stage on the same rows).

    Parameters
    ----------
    th : Thinned or None
    norm : Normalised
        The kept rows, normalised (their conventions map the file's field to Gauss in body axes).
    """
    if th is None or th.every == 1:
        return None
    from .conventions import TO_GAUSS, MagUnits, parse_axes

    c = norm.conventions
    p = parse_axes(c.mag_axes, "--mag-axes")
    k = TO_GAUSS[MagUnits(c.mag_units)] / c.mag_scale
    # normalised m = k P m_file, P a signed permutation: b = k P b_file, M = P M_file P^T / k.

    def start(model):
        out = th.algebraic.result(model)
        if out is None:
            return None
        b, m = out
        return k * (p @ b), p @ m @ p.T / k

    return start


def calibrate(norm, th: Thinned | None, **calibrate_options):
    """:func:`ecompass.pipeline.calibrate` of the kept rows, with the streamed algebraic start.

    Parameters
    ----------
    norm : Normalised
        From :func:`load`.
    th : Thinned or None
        From :func:`load` (None: the whole-file path).
    **calibrate_options
        As for :func:`ecompass.pipeline.calibrate`.

    Returns
    -------
    ecompass.pipeline.CalibrationRun
        With ``quality.chunked`` (rows read, kept, the stride) when the file was thinned.
    """
    from . import pipeline

    run = pipeline.calibrate(norm, algebraic=algebraic_start(th, norm), **calibrate_options)
    if th is not None and th.every > 1:
        q = run.calibration.quality
        q["chunked"] = {"rows": th.total, "chunks": th.chunks, "kept": int(len(th.rec)), "block_rows": th.block,
                        "every": th.every, "algebraic_samples": th.algebraic.samples}
        q["report_lines"] = list(q.get("report_lines", [])) + [
            f"chunked: {th.total} rows read in {th.chunks} chunks; the fit and its checks ran on the "
            f"{len(th.rec)} rows kept ({_kept_words(th)}), "
            + (f"its algebraic start on all {th.algebraic.samples} finite rows" if len(run.segments) == 1 else
               "its algebraic start on the kept rows of the segment used (a step change splits the log)")]
    return run
