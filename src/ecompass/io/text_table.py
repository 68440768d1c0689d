"""Delimited text tables (CSV, TSV, semicolon, whitespace), read in blocks by polars' or pyarrow's CSV parser.

Why these parsers: both are multi-threaded compiled code with correctly
rounded and strict number parsing (the same doubles as Python's
``float``; ``10_0.05`` and ``0x10`` are errors). polars is the fastest of
pandas, polars and pyarrow on our files (``bench/readers.py``) and is used
when it is already loaded, or installed (the ``fast`` extra) and the file is
huge; otherwise pyarrow, a core dependency because it also reads Parquet,
parses a large file's blocks in two threads (:func:`_parsed`), which costs
less than importing polars. All give identical arrays (tested).

What the parser is not asked to do is done here, block by block, so that
memory stays bounded by the block size plus the arrays of the columns used
(a whole-file read that polars parses, up to :data:`WHOLE_MAX_BYTES`, is
one call from the path: :func:`_parse_whole_polars`):

* the header is the first line that is neither blank nor a ``#`` comment;
  comment and blank lines may also appear between the rows;
* whitespace-separated files are turned into commas per block;
* a bad row is reported by its line number: when pyarrow refuses a block,
  the block is scanned line by line to find the first bad row and field;
* a line longer than :data:`MAX_LINE_BYTES` (``/dev/zero``, a file with no
  line ends) is refused.

Cells must be plain decimal or exponent numbers, ``nan``/``inf``, or
empty (a missing value, NaN).
"""
from __future__ import annotations

import io as _io
import os
import re
import sys

import numpy as np

from ..errors import UserError
from ..recording import Recording
from . import columns as C

#: Bytes read per block; a block is parsed in one pyarrow call.
BLOCK_BYTES = 1 << 24
#: First block of a chunked read, bytes per row asked for (a text row is 40-120 bytes).
FIRST_BLOCK_BYTES_PER_ROW = 256
#: pyarrow's own block size within one read block; several blocks let it use every core.
PARSE_BLOCK_BYTES = 1 << 20
#: Threads that parse a large file's blocks with pyarrow side by side (each call itself single-threaded,
#: without Arrow's thread pool): the machine's cores, at most 2.
PARSE_THREADS = min(2, os.cpu_count() or 1)
#: Bytes per block when blocks are parsed in threads: short enough that both threads stay busy to the end.
THREAD_BLOCK_BYTES = 1 << 22
#: The longest line accepted, bytes.
MAX_LINE_BYTES = 1 << 20
#: Bytes read before a block's end to find its last line end (a longer last line: the block is cut after reading).
PROBE_BYTES = 1 << 16
#: Cell texts taken as a missing value (``nan`` is parsed as the number NaN).
NULLS = [""]
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?|inf|infinity|nan)",
                     re.IGNORECASE)
_SKIP = re.compile(rb"(?m)^[ \t]*(?:#[^\n]*)?\r?(?:\n|\Z)")
_WS_EDGES = re.compile(rb"(?m)^[ \t]+|[ \t]+(?=\r?$)")
_WS_RUN = re.compile(rb"[ \t]+")


def _is_number(cell: str) -> bool:
    c = cell.strip()
    if len(c) >= 2 and c[0] == c[-1] == '"':
        c = c[1:-1].strip()
    return c == "" or _NUMBER.fullmatch(c) is not None


class _Layout:
    """What the first lines of a file say: delimiter, columns, where the rows start."""

    def __init__(self, delim, ncol, cols, header_line, data_offset, data_line, has_header):
        self.delim = delim                # ",", "\t", ";" or None (whitespace)
        self.ncol = ncol
        self.cols = cols
        self.header_line = header_line    # line number of the header (or first row), 1-based
        self.data_offset = data_offset    # byte offset of the first row after the header
        self.data_line = data_line        # line number of that row
        self.has_header = has_header
        self.engine = engine()            # the CSV parser; iter_blocks chooses by the file's size


def _split(line: str, delim):
    return line.split(delim) if delim else line.split()


def _open(path: str):
    try:
        return open(path, "rb")
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder; give a data file") from None
    except OSError as e:
        raise UserError(f"{path}: cannot read ({e.strerror})") from None


def _not_text(path: str, why: str) -> UserError:
    return UserError(f"{path}: not a text file ({why}); give a CSV, .npy, Parquet, MATLAB, ULog, DataFlash "
                     "or bag file")


def _read_layout(path: str, f) -> _Layout:
    """Find the header (or first row) within the first :data:`MAX_LINE_BYTES` of each line."""
    offset, lineno, pending = 0, 0, b""     # offset: file byte where ``pending`` starts
    while True:
        nl = pending.find(b"\n")
        if nl < 0:
            more = f.read(1 << 16)
            if not more:
                if not pending.strip():
                    raise UserError(f"{path}: the file has no data rows")
                nl = len(pending)
                pending += b"\n"
            else:
                pending += more
                if b"\x00" in pending:
                    raise _not_text(path, "it holds NUL bytes")
                if len(pending) > MAX_LINE_BYTES and pending.find(b"\n", 0, MAX_LINE_BYTES + 1) < 0:
                    raise UserError(f"{path}: line {lineno + 1} is longer than {MAX_LINE_BYTES >> 20} MiB; "
                                    "this is not a table of samples (one row per line)")
                continue
        raw = pending[:nl]
        lineno += 1
        line_start = offset
        if lineno == 1 and raw.startswith(b"\xef\xbb\xbf"):
            raw = raw[3:]
            line_start += 3
        try:
            line = raw.decode("utf-8").rstrip("\r")
        except UnicodeDecodeError:
            raise _not_text(path, f"line {lineno} is not UTF-8") from None
        offset += nl + 1
        pending = pending[nl + 1:]
        if line.strip() and not line.lstrip().startswith("#"):
            break
    delim = next((d for d in ("\t", ",", ";") if d in line), None)
    cells = _split(line, delim)
    has_header = not all(_is_number(c) and c.strip() for c in cells)
    if has_header:
        cols = C.from_names(path, cells, f"line {lineno}: header")
        return _Layout(delim, len(cells), cols, lineno, offset, lineno + 1, True)
    cols = C.from_count(path, len(cells), f"line {lineno}: no header and ")
    return _Layout(delim, len(cells), cols, lineno, line_start, lineno, False)


def _cut_before(f, start: int, end: int) -> int | None:
    """File offset just past the last line end in the :data:`PROBE_BYTES` before byte ``end`` (not before
    ``start``), or None."""
    lo = max(end - PROBE_BYTES, start)
    f.seek(lo)
    cut = f.read(end - lo).rfind(b"\n")
    return None if cut < 0 else lo + cut + 1


def _blocks(path: str, f, start: int, block_bytes: int, first_bytes: int | None = None):
    """Blocks of whole lines from byte ``start``: ``(offset, bytes)``; the first of ``first_bytes`` when given."""
    pos = start
    size = max(int(first_bytes or block_bytes), 1)
    file_size = os.fstat(f.fileno()).st_size
    while True:
        if pos + size < file_size:
            # The block's end found first in a small read: the block is then read once, to the
            # byte, not read whole and copied again without its cut line (16 MB per block).
            end = _cut_before(f, pos, pos + size)
            if end is not None and end > pos:
                f.seek(pos)
                yield pos, f.read(end - pos)
                pos = end
                size = max(int(block_bytes), 1)
                continue
        f.seek(pos)
        chunk = f.read(size)
        if not chunk:
            return
        cut = chunk.rfind(b"\n")
        if cut < 0:
            more = f.read(1)
            if not more and len(chunk) <= MAX_LINE_BYTES:      # the last line, without a line end
                yield pos, chunk + b"\n"
                return
            if len(chunk) >= MAX_LINE_BYTES:
                raise UserError(f"{path}: a line is longer than {MAX_LINE_BYTES >> 20} MiB (from byte {pos}); "
                                "this is not a table of samples (one row per line)")
            size *= 2                          # a block smaller than one line: read more
            continue
        yield pos, (chunk if cut == len(chunk) - 1 else chunk[:cut + 1])
        pos += cut + 1
        size = max(int(block_bytes), 1)


def _line_of(f, start: int, start_line: int, offset: int) -> int:
    """Line number at byte ``offset``, counting from ``start`` (line ``start_line``); used only for errors."""
    f.seek(start)
    line, left = start_line, offset - start
    while left > 0:
        buf = f.read(min(left, 1 << 24))
        if not buf:
            break
        line += buf.count(b"\n")
        left -= len(buf)
    return line


def _locate_error(path: str, block: bytes, first_line: int, lay: _Layout, needed: list[int], why: str):
    """The first bad line of a block pyarrow refused, as a one-line :class:`UserError`."""
    for k, raw in enumerate(block.split(b"\n")):
        lineno = first_line + k
        try:
            line = raw.decode("utf-8").rstrip("\r")
        except UnicodeDecodeError:
            raise UserError(f"{path}: line {lineno} is not UTF-8 text; fix or delete that row") from None
        if b"\x00" in raw:
            raise UserError(f"{path}: line {lineno} holds NUL bytes; fix or delete that row")
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        cells = _split(line, lay.delim)
        if len(cells) != lay.ncol:
            raise UserError(f"{path}: line {lineno}: expected {lay.ncol} fields, found {len(cells)}; "
                            "fix or delete that row")
        for j in needed:
            if not _is_number(cells[j]):
                raise UserError(f"{path}: line {lineno}: field {j + 1} is {cells[j].strip()[:40]!r}, not a number "
                                "(plain decimal or exponent numbers only); fix or delete that row")
    last = first_line + block.count(b"\n")
    raise UserError(f"{path}: lines {first_line}-{last}: cannot parse ({why[:120]}); "
                    "check the delimiter and quoting")


class _Refused(Exception):
    """pyarrow refused a block; the caller finds the line."""

    def __init__(self, needed, why):
        super().__init__(why)
        self.needed, self.why = needed, why


#: Files smaller than this are parsed by pyarrow (in :data:`PARSE_THREADS` threads) even where polars is
#: installed, unless polars is already loaded: importing polars costs about 0.2 s of CPU, and on the bench's
#: 68 MB file polars' blocks saved only 0.08-0.1 s of CPU against pyarrow's (0.26-0.28 against 0.36-0.38 s,
#: in-process, load 5), while pyarrow's two threads were as fast in wall time (best 0.22-0.34 against
#: 0.25-0.27 s). Past 2 GiB the CPU saved repays the import.
POLARS_MIN_BYTES = 1 << 31


#: Below this size (bytes) a file that neither pyarrow nor polars has been loaded for is parsed by numpy's
#: C reader (``np.loadtxt``): importing pyarrow alone costs about 0.09 s, more than parsing such a file.
NUMPY_MAX_BYTES = 1 << 21


def engine(file_bytes: int | None = None) -> str:
    """The CSV parser used for a file of ``file_bytes``: polars when loaded (or installed, for a file past
    :data:`POLARS_MIN_BYTES`), else pyarrow.

    Parameters
    ----------
    file_bytes : int, optional
        Size of the file, bytes; below :data:`NUMPY_MAX_BYTES` numpy's reader is tried first
        (:func:`_parse_numpy`: any block it does not take as it is goes to pyarrow); below
        :data:`POLARS_MIN_BYTES` pyarrow is used unless polars is already loaded (all three give the
        same numbers).
    """
    global _ENGINE
    if file_bytes is not None and file_bytes < NUMPY_MAX_BYTES and "polars" not in sys.modules \
            and "pyarrow" not in sys.modules:
        return "numpy"
    if file_bytes is not None and file_bytes < POLARS_MIN_BYTES and "polars" not in sys.modules:
        return "pyarrow"           # before the look-up: importlib.util alone costs a small file's start-up 8 ms
    if _ENGINE is None:
        import importlib.util

        _ENGINE = "polars" if importlib.util.find_spec("polars") is not None else "pyarrow"
    return _ENGINE


_ENGINE = None


def _field_counts_ok(text: bytes, delim: bytes, ncol: int) -> bool:
    """Every line of ``text`` has ``ncol`` fields (numpy: delimiters between line ends)."""
    buf = np.frombuffer(text, np.uint8)
    ends = np.flatnonzero(buf == 10)
    seps = np.flatnonzero(buf == delim[0])
    per_line = np.diff(np.searchsorted(seps, np.r_[-1, ends]))
    return bool(np.all(per_line == ncol - 1))


def _flat(pieces: list) -> np.ndarray:
    """One column of a block as one float array (its pieces concatenated)."""
    if len(pieces) == 1:
        return pieces[0]
    return np.concatenate(pieces) if pieces else np.empty(0)


def _rows(d: dict) -> int:
    """Rows of a block's ``{key: pieces}``."""
    return sum(len(v) for v in d["ax"])


def _parse_block(path: str, block: bytes, lay: _Layout) -> dict:
    """Columns of one block as the parser's own pieces, float arrays: ``{key: [(n_i,) ...]}``.

    The pieces are the parser's chunks, not copied into one array: the
    whole-file reader copies each straight into its output, once.

    The block goes to the parser as it is; only when the parser refuses it
    or returns missing values are comment, blank and whitespace-only lines
    taken out and the block parsed again (scanning every block for them
    would cost more than parsing it). A block holding a ``#`` at all (one
    memchr) is cleaned first for pyarrow, and parsed with polars' comment
    handling, which slows every line, only then.
    """
    keys = list(lay.cols.index)
    needed = [lay.cols.index[k] for k in keys]
    text = block if lay.delim is not None else _WS_RUN.sub(b",", _WS_EDGES.sub(b"", block))
    if lay.engine == "numpy":
        out = _parse_numpy(text, lay, keys, needed)
        if out is not None:
            return out
        # Missing values, comment lines, a bad row: pyarrow's path, with its line-number errors, from here on.
        lay.engine = "pyarrow"
    parse = _parse_polars if lay.engine == "polars" else _parse_pyarrow
    # pyarrow has no comment lines: one in a column that is not read would be taken as a row.
    if lay.engine == "polars" or b"#" not in text:
        try:
            out, nulls = parse(text, lay, keys, needed)
            if not nulls:
                return out
        except _Refused:
            pass
    clean = _SKIP.sub(b"", text)
    if not clean.strip():
        return {k: [] for k in keys}
    out, nulls = parse(clean, lay, keys, needed)
    # A missing value may be a row with too few fields (polars fills those with nulls).
    if nulls and not _field_counts_ok(clean if clean.endswith(b"\n") else clean + b"\n",
                                      (lay.delim or ",").encode(), lay.ncol):
        raise _Refused(needed, "a row with too few fields")
    return out


def _parse_numpy(text: bytes, lay: _Layout, keys, needed) -> dict | None:
    """A block of plain rows parsed by ``np.loadtxt`` (its C reader, correctly rounded as pyarrow's and
    polars' are), or None for anything else: a ``#``, a row with another number of fields (loadtxt would
    ignore the extra ones), an empty or non-numeric field."""
    if not text.strip():
        return None
    body = text if text.endswith(b"\n") else text + b"\n"
    if b"#" in body or b"\r" in body or not _field_counts_ok(body, (lay.delim or ",").encode(), lay.ncol):
        return None
    try:
        a = np.loadtxt(_io.BytesIO(body), delimiter=lay.delim or ",", dtype=np.float64, ndmin=2, usecols=needed,
                       quotechar='"', comments=None, encoding="latin-1")
    except ValueError:
        return None
    return {k: [np.ascontiguousarray(a[:, i])] for i, k in enumerate(keys)}


def _parse_polars(text: bytes, lay: _Layout, keys, needed):
    import polars as pl

    names = [f"c{j}" for j in range(lay.ncol)]
    try:
        # No column projection: with it polars would accept rows with too many fields.
        df = pl.read_csv(text, has_header=False, new_columns=names,
                         schema_overrides={names[j]: pl.Float64 for j in needed}, separator=lay.delim or ",",
                         quote_char='"', infer_schema=False, null_values=[""], raise_if_empty=False,
                         # polars' comment handling slows every line (0.16 -> 0.10 s for 10^6 rows):
                         # asked for only when the block holds a "#" at all.
                         comment_prefix="#" if b"#" in text else None)
    except Exception as e:  # polars raises ComputeError, ShapeError ... on a bad row
        raise _Refused(needed, str(e).splitlines()[0]) from None
    cols = [df.get_column(names[j]) for j in needed]
    nulls = sum(c.null_count() for c in cols)
    # Chunk by chunk: Series.to_numpy of a column in several chunks (one per parse thread) copies it.
    return {k: [np.asarray(p.to_numpy(), dtype=float) for p in c.get_chunks()] for k, c in zip(keys, cols)}, nulls


def _parse_pyarrow(text: bytes, lay: _Layout, keys, needed) -> dict:
    from .arrow import load_pyarrow

    pa = load_pyarrow()
    import pyarrow.csv as pcsv

    names = [f"c{j}" for j in range(lay.ncol)]
    try:
        table = pcsv.read_csv(
            # Arrow reads the bytes in place: a Python file object would be read through the GIL, in copies.
            pa.BufferReader(text),
            # No Arrow thread pool: its threads can abort the interpreter at exit (std::terminate,
            # exit -6, about 1 run in 60 here), and on 2 cores they parsed no faster.
            read_options=pcsv.ReadOptions(column_names=names, block_size=PARSE_BLOCK_BYTES, use_threads=False),
            parse_options=pcsv.ParseOptions(delimiter=lay.delim or ",", newlines_in_values=False),
            convert_options=pcsv.ConvertOptions(column_types={names[j]: pa.float64() for j in needed},
                                                include_columns=[names[j] for j in needed],
                                                null_values=NULLS, strings_can_be_null=False,
                                                quoted_strings_can_be_null=True))
    except pa.ArrowException as e:
        raise _Refused(needed, str(e).splitlines()[0]) from None
    if table.num_rows == 0:
        return {k: [] for k in keys}, 0
    cols = [table.column(names[j]) for j in needed]
    return {k: _to_float(c) for k, c in zip(keys, cols)}, sum(c.null_count for c in cols)


def _to_float(col) -> list:
    """A float64 pyarrow column as numpy arrays, one per chunk, nulls as NaN (no pandas detour)."""
    if col.null_count:
        import pyarrow.compute as pc

        col = pc.fill_null(col, np.nan)
    # The data buffer itself, as Array.to_numpy would give it without nulls: to_numpy imports
    # pandas when it is installed (0.5 s of a small file's start-up).
    return [np.frombuffer(c.buffers()[1], np.float64, len(c), c.offset * 8) for c in col.chunks]


def _layout_of(path: str) -> _Layout:
    with _open(path) as f:
        return _read_layout(path, f)


#: Files up to this size (bytes) that polars parses are parsed whole, in one call from the path
#: (:func:`_parse_whole_polars`); larger ones block by block, so that memory stays bounded.
WHOLE_MAX_BYTES = 1 << 28


def _parse_whole_polars(path: str, f, lay: _Layout, size: int) -> dict | None:
    """The whole file's columns in one polars call from its path, or None where the blocks must decide.

    polars maps the file itself and spreads one call over all its threads: on
    the bench's 68 MB file this parses as fast as a plain ``pl.read_csv`` of the
    file, where 16 MB blocks read into Python cost a 68 MB copy and left
    polars' threads idle between the blocks. The call's options are those of
    a block (:func:`_parse_polars`), so the numbers are the same. Anything the
    block path treats apart (a ``#``, a missing value or a short row, a row
    polars refuses, a byte-order mark before a first row without a header,
    whitespace separators, no rows) returns None, and the file is read in
    blocks from the start, with that path's line-number errors.
    """
    if lay.engine != "polars" or lay.delim is None or size > WHOLE_MAX_BYTES:
        return None
    import mmap

    with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
        # The rows must start at a line start (no BOM before an unnamed first row), and hold no "#".
        start = m.rfind(b"\n", 0, lay.data_offset) + 1
        if start != lay.data_offset or start >= size or m.find(b"#", start) >= 0:
            return None
    import polars as pl

    keys = list(lay.cols.index)
    needed = [lay.cols.index[k] for k in keys]
    names = [f"c{j}" for j in range(lay.ncol)]
    try:
        # skip_lines counts line ends only (no quoting), as _read_layout does.
        df = pl.read_csv(path, has_header=False, skip_lines=lay.data_line - 1, new_columns=names,
                         schema_overrides={names[j]: pl.Float64 for j in needed}, separator=lay.delim,
                         quote_char='"', infer_schema=False, null_values=[""], raise_if_empty=False)
    except Exception:  # polars raises ComputeError, ShapeError ... on a bad row: the blocks name it
        return None
    cols = [df.get_column(names[j]) for j in needed]
    if df.height == 0 or any(c.null_count() for c in cols):
        return None
    return {k: [np.asarray(p.to_numpy(), dtype=float) for p in c.get_chunks()] for k, c in zip(keys, cols)}


def iter_blocks(path: str, block_bytes: int = BLOCK_BYTES, first_bytes: int | None = None, whole: bool = False):
    """Parse a text table block by block.

    Parameters
    ----------
    path : str
        Text file.
    block_bytes : int
        Bytes read per block.
    first_bytes : int, optional
        Bytes of the first block (a caller that wants only the first rows).
    whole : bool
        Parse a file up to :data:`WHOLE_MAX_BYTES` that polars reads in one call, as one block
        (a caller that keeps every row anyway).

    Yields
    ------
    (Layout, dict)
        The file's layout and ``{key: [float array, ...]}`` of each block's
        rows, each column in the parser's pieces (time still in the file's units).
    """
    with _open(path) as f:
        if not f.seekable():
            raise UserError(f"{path}: is a pipe or stream, not a file; save the data to a file and give that")
        lay = _read_layout(path, f)
        size = os.fstat(f.fileno()).st_size
        lay.engine = engine(size)
        if whole and first_bytes is None:
            data = _parse_whole_polars(path, f, lay, size)
            if data is not None:
                yield lay, data
                return
        threads = PARSE_THREADS if lay.engine == "pyarrow" and size - lay.data_offset > THREAD_BLOCK_BYTES else 1
        # A caller that asked for a short first block may want no more: that one is parsed before any other.
        first_alone = first_bytes is not None and first_bytes < block_bytes
        if threads > 1:
            block_bytes = min(block_bytes, THREAD_BLOCK_BYTES)
            first_bytes = first_bytes if first_alone or first_bytes is None else min(first_bytes, block_bytes)
        blocks = _blocks(path, f, lay.data_offset, block_bytes, first_bytes)
        for pos, block, parsed in _parsed(path, blocks, lay, threads, first_alone):
            try:
                data = parsed()
            except _Refused as r:
                with _open(path) as g:
                    first = _line_of(g, lay.data_offset, lay.data_line, pos)
                _locate_error(path, block, first, lay, r.needed, r.why)
            yield lay, data


def _parsed(path: str, blocks, lay: _Layout, threads: int, first_alone: bool):
    """``(offset, bytes, parsed)`` per block, in the file's order; ``parsed()`` returns the block's columns
    (:func:`_parse_block`) or raises :class:`_Refused`.

    With ``threads`` > 1 the next blocks are parsed in that many threads while the caller copies the
    current one's columns (pyarrow's parser releases the GIL); at most ``threads`` + 1 blocks are held.
    The first refused block in the file's order is the one reported, as in the serial path.
    """
    if threads <= 1:
        for pos, block in blocks:
            yield pos, block, (lambda b=block: _parse_block(path, b, lay))
        return
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    from .arrow import load_pyarrow

    load_pyarrow()
    import pyarrow.csv  # noqa: F401  (imported here, not in two threads at once)

    pool = ThreadPoolExecutor(threads, thread_name_prefix="ecompass-csv")
    pending = deque()
    try:
        if first_alone:
            for pos, block in blocks:
                yield pos, block, (lambda b=block: _parse_block(path, b, lay))
                break
        for pos, block in blocks:
            pending.append((pos, block, pool.submit(_parse_block, path, block, lay).result))
            if len(pending) > threads:
                yield pending.popleft()
        while pending:
            yield pending.popleft()
    finally:
        # A caller that stops early (or an error) leaves no thread behind: queued blocks are dropped.
        pool.shutdown(wait=True, cancel_futures=True)


def _iter_data(path: str, block_bytes: int, first_bytes: int | None = None, whole: bool = False):
    """``(layout, data, t0)`` per block, time scaled to seconds, ``t0`` the file's first finite time."""
    lay, t0, held = None, None, []
    for lay, data in iter_blocks(path, block_bytes, first_bytes, whole):
        if "t" in lay.cols.index:
            if lay.cols.t_scale != 1.0:
                data["t"] = [v * lay.cols.t_scale for v in data["t"]]
            if t0 is None:
                t0 = next((x for x in map(C.first_finite, data["t"]) if x is not None), None)
                if t0 is None:
                    held.append(data)          # wait for the first finite time
                    continue
        for d in held + [data]:
            yield lay, d, t0
        held = []
    if lay is None:
        raise UserError(f"{path}: the file has a header but no data rows")
    if held:
        C.time_origin(path, np.concatenate([_flat(d["t"]) for d in held]))


def _take(pieces: list, a: int, b: int) -> list:
    """Rows ``a:b`` of a column's pieces, as views of them."""
    out, start = [], 0
    for v in pieces:
        end = start + len(v)
        if end > a and start < b:
            out.append(v[max(a - start, 0):min(b, end) - start])
        if end >= b:
            break
        start = end
    return out


def _rechunk(blocks, rows: int):
    """Re-cut a stream of blocks' ``{key: pieces}`` into stacked arrays of exactly ``rows`` rows (the last one
    shorter); each piece is copied once, into its chunk."""
    out, have = None, 0
    for d in blocks:
        n = _rows(d)
        a = 0
        while a < n:
            if out is None:
                out = _Arrays(rows, "t" in d, "gx" in d)
            take = min(rows - have, n - a)
            out.put(have, {k: _take(v, a, a + take) for k, v in d.items()})
            have += take
            a += take
            if have == rows:
                yield out.trimmed(rows)
                out, have = None, 0
    if have:
        yield out.trimmed(have)


def iter_text_table(path: str, rows: int | None = None, rate: float | None = None,
                    block_bytes: int = BLOCK_BYTES, **_ignored):
    """Read a text table as :class:`Recording` chunks of ``rows`` rows (the last may be shorter).

    Parameters
    ----------
    path : str
        Text file.
    rows : int, optional
        Rows per chunk; None: one chunk per block read.
    rate : float, optional
        Sample rate, Hz, for a file without a time column.
    block_bytes : int
        Bytes read per block.

    Yields
    ------
    Recording
        ``t`` on the whole file's origin (its first finite time), so the
        concatenated chunks equal :func:`read_text_table`'s result.
    """
    state = {}
    # Chunks do not depend on the block size: a short first block serves a caller that
    # reads only the first rows (whether a file has a gyro) without parsing 16 MB.
    first = None if rows is None else min(block_bytes, max(1 << 16, int(rows) * FIRST_BLOCK_BYTES_PER_ROW))

    def blocks():
        for lay, d, t0 in _iter_data(path, block_bytes, first):
            state.update(lay=lay, t0=t0)
            yield d

    offset = 0
    if rows is None:
        stream = ({k: _flat(v) for k, v in d.items()} for d in blocks())
    else:
        stream = _rechunk(blocks(), int(rows))
    for d in stream:
        n = len(d["accel"] if "accel" in d else d["ax"])
        if n == 0:
            continue
        yield C.build(path, "csv", state["lay"].cols, d, state["t0"], rate, offset)
        offset += n
    if offset == 0:
        raise UserError(f"{path}: the file has {'a header but ' if state.get('lay') and state['lay'].has_header else ''}"
                        "no data rows")


def read_text_table(path: str, rate: float | None = None, block_bytes: int = BLOCK_BYTES, **_ignored) -> Recording:
    """Read a delimited text file (comma, tab, semicolon or whitespace) whole.

    Each block is copied once, straight into the output arrays, which are
    sized from the file size and the first block's bytes per row (and grown
    if that was short): peak memory is the arrays plus one block (plus the
    parsed columns of a file polars reads whole, :data:`WHOLE_MAX_BYTES`).

    Parameters
    ----------
    path : str
        Text file.
    rate : float, optional
        Sample rate, Hz, for a file without a time column (``--rate``).
    block_bytes : int
        Bytes read per block.
    """
    import os

    lay, t0, out, n = None, None, None, 0
    size = os.path.getsize(path) if os.path.isfile(path) else 0
    for lay, d, t0 in _iter_data(path, block_bytes, whole=True):
        k = _rows(d)
        if out is None:
            per_row = max(block_bytes if k == 0 else min(block_bytes, size) / max(k, 1), 1.0)
            out = _Arrays(int(size / per_row * 1.02) + k + 1024, "t" in d, "gx" in d)
        out.put(n, d)
        n += k
    if n == 0:
        raise UserError(f"{path}: the file has {'a header but ' if lay.has_header else ''}no data rows")
    return C.build(path, "csv", lay.cols, out.trimmed(n), t0, rate, 0)


class _Arrays:
    """Growable output arrays: ``t`` (N,), ``accel``/``mag``/``gyro`` (N, 3)."""

    def __init__(self, cap: int, has_t: bool, has_gyro: bool):
        self.a = {"accel": _fresh((cap, 3)), "mag": _fresh((cap, 3))}
        if has_t:
            self.a["t"] = _fresh((cap,))
        if has_gyro:
            self.a["gyro"] = _fresh((cap, 3))

    def put(self, at: int, d: dict) -> None:
        """Copy ``{key: [pieces]}`` (one block's columns) into rows ``at``... of the arrays."""
        k = _rows(d)
        cap = len(self.a["accel"])
        if at + k > cap:
            new = max(2 * cap, at + k)
            for name, v in self.a.items():
                grown = np.empty((new,) + v.shape[1:])
                grown[:at] = v[:at]
                self.a[name] = grown
        for name, keys in (("accel", ("ax", "ay", "az")), ("mag", ("mx", "my", "mz")), ("gyro", ("gx", "gy", "gz"))):
            if name in self.a:
                for j, key in enumerate(keys):
                    _fill(self.a[name][:, j], at, d[key])
        if "t" in self.a:
            _fill(self.a["t"], at, d["t"])

    def trimmed(self, n: int) -> dict:
        return {name: v[:n] for name, v in self.a.items()}


#: Output arrays from this size (bytes) get their own anonymous memory map (:func:`_fresh`).
FRESH_MAP_BYTES = 1 << 22


def _fresh(shape: tuple) -> np.ndarray:
    """An uninitialised float64 array; a large one in its own anonymous memory map.

    numpy asks the kernel for transparent huge pages on every large array, and where memory is mostly
    page cache the kernel compacts memory on the first touch of each 2 MB page: filling the 56 MB of a
    10^6-row table's output took 0.25 s of system time so, 0.06 s in ordinary pages. The reader's own
    output is filled once, column by column, and gains nothing from huge pages.
    """
    size = int(np.prod(shape)) * 8
    if size < FRESH_MAP_BYTES:
        return np.empty(shape)
    import mmap

    return np.frombuffer(mmap.mmap(-1, size), np.float64).reshape(shape)


def _fill(dst: np.ndarray, at: int, pieces: list) -> None:
    """Copy a column's pieces into ``dst[at:]``, one after the other."""
    for v in pieces:
        dst[at:at + len(v)] = v
        at += len(v)
