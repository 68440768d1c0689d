"""The heading of a log of any length, chunk by chunk in bounded memory.

The same stages as :func:`ecompass.pipeline.compute_heading` (read,
normalise, apply, heading, write), on chunks of :data:`CHUNK_ROWS` rows from
:func:`ecompass.io.iter_chunks`: memory is one chunk's arrays and one block of
output text, whatever the length of the file.

Conventions are resolved once, on the first chunk, exactly as for a whole
file (given options, the format's own, the calibration's, or detected), and
then held fixed for the rest of the file, so every chunk is treated alike.
When the file is longer than one chunk and something was detected from the
data, a note says it was on the first chunk's rows. The checks of a
calibration against the data (field strength, |m_cal| spread, dip) run on
every chunk: a later chunk that fails them is refused (nothing is written)
or flagged, naming its rows. A file of one chunk gives byte-for-byte the
output of the whole-file path.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field


from . import io
from .errors import UserError
from .normalise import Normalised, normalise

#: Rows per chunk: about 80 MB of float64 arrays, and fast numpy passes.
CHUNK_ROWS = 1_000_000


@dataclass
class HeadingStream:
    """What a streamed heading run did.

    Attributes
    ----------
    messages : list of str
        Convention notes (what was detected, why, and the flag that overrides it).
    notes : list of str
        Where the file's conventions and the calibration's differ, and what was done.
    warnings : list of str
        Calibration checks that did not pass cleanly.
    rows, unusable : int
        Rows written, and rows whose heading is NaN.
    chunks : int
        Chunks read.
    """

    messages: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    rows: int = 0
    unusable: int = 0
    chunks: int = 0


def stream_heading(path: str, output: str, cal=None, cal_path: str = "the calibration",
                   inclination_deg: float | None = None, declination_deg: float | None = None,
                   rows: int = CHUNK_ROWS, say=None, inputs: tuple = (), earth: str = "ned", fusion: str = "auto",
                   **options) -> HeadingStream:
    """Write roll, pitch and heading for every row of ``path`` to ``output``, chunk by chunk.

    Parameters
    ----------
    path : str
        Data file (any format :func:`ecompass.io.iter_chunks` takes).
    output : str
        Output file (``.parquet``/``.pq``: typed columns; else CSV; ``-``: stdout).
    cal : ecompass.calfile.Calibration, optional
        Calibration to apply (None: the field as it is).
    cal_path : str
        The calibration's file name, for messages.
    inclination_deg : float, optional
        Expected inclination, degrees, positive down (resolves the accelerometer sign).
    declination_deg : float, optional
        Declination, degrees east: adds ``true_heading_deg``.
    rows : int
        Rows per chunk.
    say : callable, optional
        Called with each note line as soon as it is known (before the long write).
    inputs : tuple of str
        Input paths the output must not overwrite.
    earth : {"ned", "enu"}
        Earth frame of the quaternion columns.
    fusion : {"auto", "off"}
        Only worded into the notes: this path is the per-sample heading.
    **options
        Convention and reader options (``None`` = not given).

    Returns
    -------
    HeadingStream
    """
    from . import pipeline
    from .write_columns import stream_writer

    conv, rd = pipeline.split_options(options)
    chunks = io.iter_chunks(path, rows=rows, **rd)
    first = next(chunks)
    out = HeadingStream()
    if cal is not None:
        from . import consistency

        opts, out.notes = consistency.heading_conventions(first, cal, conv, cal_path)
    else:
        opts = dict(conv)
    norm = normalise(first, inclination_deg=inclination_deg, **opts)
    if cal is None:
        from .consistency import check_own_axes

        check_own_axes(first, norm, conv)
    norm.warnings += pipeline.units_check(norm, path, calibrated=cal is not None)
    if cal is not None:
        cal, note = consistency.calibration_in_axes(cal, norm.conventions.accel_axes, norm.conventions.mag_axes,
                                                    cal_path, norm.conventions.forward)
        out.notes += [note] if note else []
        out.warnings = pipeline.check_calibration(norm, cal, path, cal_path, inclination_deg=inclination_deg)
    out.warnings[:0] = norm.warnings
    out.messages = [f"{path}: {w}" for w in first.info.get("warnings", [])] + list(norm.messages)
    fixed = {k: getattr(norm.conventions, k) for k in pipeline.CONVENTION_KEYS}
    time_name = pipeline.time_column(first)          # "sample" when the file has no times
    second = next(chunks, None)
    if second is not None and norm.conventions.detected:
        out.messages.append(f"conventions detected on the first {len(first)} rows (the file is read in chunks of "
                            f"{rows} rows) and held for the whole file"
                            + ("; the calibration is checked on every chunk" if cal is not None else ""))
    if say is not None:
        for m in out.messages + out.notes:
            say("note: " + m)
        for w in out.warnings:
            say("warning: " + w)

    # Hold no chunk longer than its turn: memory is one chunk at a time.
    pending = [norm] + ([] if second is None else [second])
    several = second is not None
    del first, norm, second

    def pieces():
        while pending:
            item = pending.pop(0)
            yield item if isinstance(item, Normalised) else later_normalise(item, path, out.rows,
                                                                            inclination_deg=inclination_deg, **fixed)
        for rec in chunks:
            yield later_normalise(rec, path, out.rows, inclination_deg=inclination_deg, **fixed)

    from .heading_rows import HeadingBlocks
    from .heading_run import run_heading

    x_up = 0
    refs = None
    later = _LaterChunks(path, cal, cal_path, out, say)
    writer = stream_writer(output, inputs, {"mag_disturbed": 0})
    with writer:
        for part in pieces():
            if out.chunks:
                # Every chunk is checked as the first was: a later one in other units, or from another
                # sensor, is refused (nothing is written) or flagged, naming its rows.
                later.check(part, out.rows)
            # The disturbance test's references come from the first chunk and are held, like the conventions.
            res = run_heading(part, None, cal, fusion="off" if fusion == "off" else "auto", earth=earth,
                              inclination_deg=inclination_deg, references=refs, rows_later=True)
            refs = (res.field_ref_g, res.inclination_ref_deg)
            if out.chunks == 0 and say is not None:
                for m in res.messages:
                    say("note: " + m + (" (first chunk)" if several else ""))
            # Every decision is taken: the rows are computed block by block while the blocks before
            # are formatted and written.
            blocks = HeadingBlocks(res.t, res.rows, res.mag_disturbed, time_name, declination_deg)
            writer.write_rows(len(res.t), blocks.fill)
            out.rows += len(res.t)
            out.unusable += blocks.unusable
            out.chunks += 1
            x_up += blocks.x_vertical
            del part, res, blocks         # before the next chunk is read
    later.finish()
    from .physical import x_vertical_warning

    w = x_vertical_warning(x_up, out.rows)
    if w:
        out.warnings.append(w)
        if say is not None:
            say("warning: " + w)
    return out


class _LaterChunks:
    """The checks of the first chunk, run on every later chunk (:func:`ecompass.pipeline.check_calibration`
    and the normalisation's own warnings), with each kind of warning said once and then counted."""

    def __init__(self, path, cal, cal_path, out: HeadingStream, say):
        self.path, self.cal, self.cal_path, self.out, self.say = path, cal, cal_path, out, say
        self.seen = {}

    def check(self, part: Normalised, start: int) -> None:
        from . import pipeline

        where = f"{self.path} rows {start + 1}-{start + len(part.t)}"
        found = list(part.warnings)
        if self.cal is not None:
            found += pipeline.check_calibration(part, self.cal, where, self.cal_path)
        for w in found:
            # The same check on another chunk differs only in its numbers: say it once, then count.
            key = re.sub(r"[-+\d.]+", "#", w.replace(where, ""))
            first, n = self.seen.get(key, (w, 0))
            self.seen[key] = (first, n + 1)
            if n == 0:
                self.out.warnings.append(w)
                if self.say is not None:
                    self.say("warning: " + w)

    def finish(self) -> None:
        for first, n in self.seen.values():
            if n > 1:
                w = f"{self.path}: the same warning came on {n} chunks in all (the first: {first[:80]}...)"
                self.out.warnings.append(w)
                if self.say is not None:
                    self.say("warning: " + w)


def later_normalise(rec, path: str, start: int, **options) -> Normalised:
    """:func:`ecompass.normalise.normalise` of a later chunk; a refusal names the chunk's rows."""
    try:
        return normalise(rec, **options)
    except UserError as e:
        msg = str(e).removeprefix(f"{path}: ")
        raise UserError(f"{path} rows {start + 1}-{start + len(rec.t)}: {msg}") from None
