"""Delimited text tables (CSV, TSV, semicolon, whitespace), read in blocks with pyarrow's CSV parser.

Why pyarrow: its parser is multi-threaded C++ and within a few percent of
polars and pandas on our files (``bench/readers.py``), it parses numbers
with correct rounding (the same doubles as Python's ``float``) and
strictly (``10_0.05`` and ``0x10`` are errors), and pyarrow is already the
Parquet dependency.

What the parser is not asked to do is done here, block by block, so that
memory stays bounded by the block size plus the arrays of the columns used:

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
import re

import numpy as np

from ..errors import UserError
from ..recording import Recording
from . import columns as C

#: Bytes read per block; a block is parsed in one pyarrow call.
BLOCK_BYTES = 1 << 24
#: The longest line accepted, bytes.
MAX_LINE_BYTES = 1 << 20
#: Cell texts taken as a missing value.
NULLS = ["", "nan", "NaN", "NAN", "-nan", "-NaN", "+nan"]
_NUMBER = re.compile(r"[+-]?(?:\d+\.?\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?|inf|infinity|nan)",
                     re.IGNORECASE)
_SKIP = re.compile(rb"(?m)^[ \t]*(?:#[^\n]*)?\r?(?:\n|\Z)")
_WS_EDGES = re.compile(rb"(?m)^[ \t]+|[ \t]+(?=\r?$)")
_WS_RUN = re.compile(rb"[ \t]+")


def _is_number(cell: str) -> bool:
    c = cell.strip()
    if len(c) >= 2 and c[0] == c[-1] == '"':
        c = c[1:-1].strip()
    return c in NULLS or _NUMBER.fullmatch(c) is not None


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


def _blocks(path: str, f, start: int, block_bytes: int):
    """``(first line number, bytes)`` blocks of whole lines from byte ``start``."""
    f.seek(start)
    carry = b""
    while True:
        chunk = f.read(block_bytes)
        if not chunk:
            break
        buf = carry + chunk if carry else chunk
        cut = buf.rfind(b"\n")
        if cut < 0:
            if len(buf) > MAX_LINE_BYTES:
                raise UserError(f"{path}: a line is longer than {MAX_LINE_BYTES >> 20} MiB (after byte {start}); "
                                "this is not a table of samples (one row per line)")
            carry = buf
            continue
        if len(buf) - cut - 1 > MAX_LINE_BYTES:
            raise UserError(f"{path}: a line is longer than {MAX_LINE_BYTES >> 20} MiB; "
                            "this is not a table of samples (one row per line)")
        yield buf[:cut + 1]
        carry = buf[cut + 1:]
    if carry:
        yield carry + b"\n"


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


def _parse_block(path: str, block: bytes, first_line: int, lay: _Layout) -> dict:
    """Columns of one block as float arrays ``{key: (n,)}``."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    text = block
    if lay.delim is None:
        text = _WS_RUN.sub(b",", _WS_EDGES.sub(b"", text))
    if b"#" in text or b"\n \n" in text or b"\n\t\n" in text or text[:1] in (b" ", b"\t", b"#"):
        text = _SKIP.sub(b"", text)
    keys = list(lay.cols.index)
    needed = [lay.cols.index[k] for k in keys]
    names = [f"c{j}" for j in range(lay.ncol)]
    try:
        table = pcsv.read_csv(
            _io.BytesIO(text),
            read_options=pcsv.ReadOptions(column_names=names, block_size=max(1 << 20, min(len(text) + 1, 1 << 26))),
            parse_options=pcsv.ParseOptions(delimiter=lay.delim or ",", newlines_in_values=False),
            convert_options=pcsv.ConvertOptions(column_types={names[j]: pa.float64() for j in needed},
                                                include_columns=[names[j] for j in needed],
                                                null_values=NULLS, strings_can_be_null=False,
                                                quoted_strings_can_be_null=True))
    except pa.ArrowInvalid as e:
        _locate_error(path, block, first_line, lay, needed, str(e).splitlines()[0])
    except pa.ArrowException as e:
        raise UserError(f"{path}: lines from {first_line}: cannot parse ({str(e).splitlines()[0][:120]})") from None
    if table.num_rows == 0:
        return {k: np.empty(0) for k in keys}
    return {k: table.column(names[j]).to_numpy() for k, j in zip(keys, needed)}


def _layout_of(path: str) -> _Layout:
    with _open(path) as f:
        return _read_layout(path, f)


def iter_blocks(path: str, block_bytes: int = BLOCK_BYTES):
    """Parse a text table block by block.

    Parameters
    ----------
    path : str
        Text file.
    block_bytes : int
        Bytes read per block.

    Yields
    ------
    (Layout, dict)
        The file's layout and ``{key: float array}`` of each block's rows
        (time still in the file's units).
    """
    with _open(path) as f:
        lay = _read_layout(path, f)
        line = lay.data_line
        for block in _blocks(path, f, lay.data_offset, block_bytes):
            yield lay, _parse_block(path, block, line, lay)
            line += block.count(b"\n")


def iter_text_table(path: str, rows: int | None = None, rate: float | None = None,
                    block_bytes: int = BLOCK_BYTES, **_ignored):
    """Read a text table as :class:`Recording` chunks of at most ``rows`` rows (all the file when None).

    Parameters
    ----------
    path : str
        Text file.
    rows : int, optional
        Rows per chunk (the last may be shorter); None: one chunk per block.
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
    lay = None
    t0 = None
    held = []          # parsed blocks waiting for the first finite time
    offset = 0
    for lay, data in iter_blocks(path, block_bytes):
        if "t" in lay.cols.index:
            data["t"] = data["t"] * lay.cols.t_scale
            if t0 is None:
                t0 = C.first_finite(data["t"])
                if t0 is None:
                    held.append(data)
                    continue
        for d in held + [data]:
            for rec in _split_rows(path, lay, d, t0, rate, offset, rows):
                offset += len(rec)
                yield rec
        held = []
    if lay is None:
        raise UserError(f"{path}: the file has a header but no data rows")
    if held:
        C.time_origin(path, np.concatenate([d["t"] for d in held]))
    if offset == 0:
        raise UserError(f"{path}: the file has {'a header but ' if lay.has_header else ''}no data rows")


def _split_rows(path, lay, data, t0, rate, offset, rows):
    n = len(data["ax"])
    step = n if not rows else int(rows)
    for a in range(0, n, max(step, 1)):
        part = {k: v[a:a + step] for k, v in data.items()}
        yield C.build(path, "csv", lay.cols, part, t0, rate, offset + a)


def read_text_table(path: str, rate: float | None = None, **_ignored) -> Recording:
    """Read a delimited text file (comma, tab, semicolon or whitespace) whole.

    Parameters
    ----------
    path : str
        Text file.
    rate : float, optional
        Sample rate, Hz, for a file without a time column (``--rate``).
    """
    from .chunks import concat

    return concat(iter_text_table(path, rows=None, rate=rate))

