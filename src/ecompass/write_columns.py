"""Write named numeric columns: fixed-decimal CSV text, or typed Parquet.

The CSV text is exactly what ``printf("%.<p>f")`` (and so ``np.savetxt``)
writes, built with whole-column numpy arithmetic instead of one Python
format call per value: each value is scaled to an integer of ``p`` decimals,
its digits are laid into a byte matrix (right-aligned, padded), and the
padding is squeezed out. Values whose scaled product lies within rounding of
a half-way point are formatted by Python's ``%`` instead, so the last digit
is the correctly rounded one. ``nan`` and ``inf`` are written as
``nan``, ``inf`` and ``-inf``.

Rows are formatted in blocks of :data:`BLOCK_ROWS`, so a writer can stream a
table of any length in bounded memory (:func:`csv_blocks`). Where the
package's compiled kernels are built (:mod:`ecompass.compiled`), a block is
written by ``c/host/fixed_text.c``, the same arithmetic value by value, in
one pass instead of one numpy pass per digit; the text is the same.
"""
from __future__ import annotations

import ctypes
import os

import numpy as np

#: Rows formatted at a time (about 3 MB of text for the heading table).
BLOCK_ROWS = 65536
#: Rows per block of :meth:`stream_writer.write_rows`: the block's inputs, outputs and text stay in a core's
#: cache (2 MB here) between its computation and its formatting.
PIPE_ROWS = 16384
#: Threads formatting the blocks of a table longer than one block (1: in the caller's thread).
FORMAT_THREADS = min(2, os.cpu_count() or 1)
#: Default decimals: seconds to the microsecond, angles to 1e-4 deg.
DEFAULT_DECIMALS = 4
TIME_DECIMALS = 6
_PAD = 0
# ECOMPASS_FIXED_MAX_DECIMALS in c/include/ecompass_fixed_text.h.
_MAX_COMPILED_DECIMALS = 17
# Beyond this the scaled value is no longer an exact float64 integer.
_EXACT = 2.0 ** 52


def decimals_for(names, precision: dict | None = None) -> list:
    """Decimals for each column name (``t``: 6, others 4, unless ``precision`` says)."""
    precision = precision or {}
    return [int(precision.get(n, TIME_DECIMALS if n == "t" else DEFAULT_DECIMALS)) for n in names]


def _slow_field(x: np.ndarray, p: int) -> list:
    return [("%." + str(p) + "f") % v for v in x.tolist()]


def _fixed_field(x: np.ndarray, p: int) -> np.ndarray | None:
    """``'%.{p}f'`` of every value as a right-aligned (n, W) uint8 matrix (0 = padding).

    Returns None when some value is too large for the exact integer path.
    """
    n = len(x)
    finite = np.isfinite(x)
    a = np.where(finite, np.abs(x), 0.0)
    with np.errstate(over="ignore"):          # a huge value becomes inf here and takes printf's path
        y = a * (10.0 ** p)
    if n and y.max() >= _EXACT:
        return None
    q = np.rint(y)
    # Near a half-way point the rounded product may round the other way from
    # the exact decimal value: let printf decide those few.
    near = np.abs(y - np.floor(y) - 0.5) <= y * 4.5e-16 + 1e-300
    if near.any():
        idx = np.flatnonzero(near & finite)
        q[idx] = [float(s.replace(".", "")) for s in _slow_field(a[idx], p)]
    # Digits from the right: at least p + 1 of them ("0.0050").
    nd_max = p + 1
    top = q.max() if n else 0.0
    while top >= 10.0 ** nd_max:
        nd_max += 1
    width = nd_max + (2 if p else 1)          # sign + digits (+ point)
    width = max(width, 4)                     # room for "-inf"
    out = np.zeros((n, width), np.uint8)
    r = q
    nd = np.full(n, p + 1, np.int16)
    col = width - 1
    for k in range(nd_max):
        if k == p and p:
            out[:, col] = ord(".")
            col -= 1
        r1 = np.floor(r / 10.0)
        digit = (r - 10.0 * r1).astype(np.uint8)
        digit += ord("0")
        if k > p:
            # A leading zero beyond the units digit is padding.
            lead = r == 0.0
            digit[lead] = _PAD
            nd += ~lead
        out[:, col] = digit
        col -= 1
        r = r1
    neg = np.signbit(x) & finite
    if neg.any():
        rows = np.flatnonzero(neg)
        out[rows, width - 1 - nd[rows] - (1 if p else 0)] = ord("-")
    if not finite.all():
        for word, sel in ((b"nan", np.isnan(x)), (b"inf", x == np.inf), (b"-inf", x == -np.inf)):
            if sel.any():
                out[sel] = _PAD
                out[np.ix_(np.flatnonzero(sel), np.arange(width - len(word), width))] = \
                    np.frombuffer(word, np.uint8)
    return out


def _compiled_block(arrs: list, decimals: list) -> bytes | None:
    """:func:`format_csv_block` by the compiled kernel, or None (not built, or a value it leaves to printf)."""
    from . import compiled

    lib = compiled.columns()
    if lib is None or not all(0 <= p <= _MAX_COMPILED_DECIMALS for p in decimals):
        return None
    cols = [np.ascontiguousarray(x, np.float64) for x in arrs]
    ptrs = (ctypes.c_void_p * len(cols))(*[compiled.address(c) for c in cols])
    decs = (ctypes.c_int * len(cols))(*decimals)
    # '-' + up to 16 digits (the scaled value is below 2**52) or p + 1 of them, '.', separator;
    # and 8 bytes that the kernel may write past the last field.
    out = np.empty(len(cols[0]) * sum(max(p + 1, 16) + 3 for p in decimals) + 8, np.uint8)
    m = lib.ecompass_fixed_csv(len(cols[0]), len(cols), ptrs, decs, compiled.address(out))
    return None if m < 0 else out[:m].tobytes()


def format_csv_block(arrs: list, decimals: list, compiled: bool = True) -> bytes:
    """CSV rows (no header) for equal-length 1-D float columns, as bytes.

    Parameters
    ----------
    arrs : list of numpy.ndarray
        Equal-length columns (any unit; written as given).
    decimals : list of int
        Decimals per column.
    compiled : bool
        Use the compiled kernel where it is built (False: the numpy code, same text).
    """
    n = len(arrs[0]) if arrs else 0
    if n == 0:
        return b""
    if compiled:
        text = _compiled_block(arrs, decimals)
        if text is not None:
            return text
    fields = []
    for x, p in zip(arrs, decimals):
        f = _fixed_field(np.asarray(x, float), p)
        if f is None:                                     # huge values: printf row by row
            return "".join(",".join(r) + "\n" for r in zip(*[_slow_field(np.asarray(c, float), q)
                                                               for c, q in zip(arrs, decimals)])).encode()
        fields.append(f)
    width = sum(f.shape[1] for f in fields) + len(fields)
    mat = np.empty((n, width), np.uint8)
    c = 0
    for i, f in enumerate(fields):
        mat[:, c:c + f.shape[1]] = f
        c += f.shape[1]
        mat[:, c] = ord(",") if i < len(fields) - 1 else ord("\n")
        c += 1
    return mat[mat != _PAD].tobytes()


def csv_blocks(columns: dict, precision: dict | None = None, header: bool = True):
    """Yield the CSV text of ``columns`` (name -> 1-D array) in blocks of bytes.

    Parameters
    ----------
    columns : dict of str to numpy.ndarray
        Equal-length columns, in output order; units are the caller's
        (seconds and degrees for the heading table).
    precision : dict of str to int, optional
        Decimals per column (default: ``t`` 6, others 4).
    header : bool
        Start with the line of column names.
    """
    names = list(columns)
    dec = decimals_for(names, precision)
    arrs = [np.asarray(columns[k], float) for k in names]
    if header:
        yield (",".join(names) + "\n").encode()
    n = len(arrs[0]) if arrs else 0
    starts = range(0, n, BLOCK_ROWS)
    if len(starts) < 2 or FORMAT_THREADS < 2:
        for i in starts:
            yield format_csv_block([a[i:i + BLOCK_ROWS] for a in arrs], dec)
        return
    yield from _formatted(([a[i:i + BLOCK_ROWS] for a in arrs] for i in starts), dec)


def _formatted(blocks, dec: list):
    """The CSV text of each block of ``blocks`` (lists of column arrays), in order, formatted on
    :data:`FORMAT_THREADS` threads ahead of the caller.

    The compiled kernel runs without the GIL: while the caller writes a block's text, the next
    FORMAT_THREADS blocks are formatted. A block is taken from ``blocks`` only once the one
    FORMAT_THREADS + 1 places before it is formatted, so a source that refills FORMAT_THREADS + 1
    buffers in turn (:meth:`stream_writer.write_rows`) never overwrites one still being read.

    Parameters
    ----------
    blocks : iterable of list of numpy.ndarray
        Each block's columns, in output order.
    dec : list of int
        Decimals per column.
    """
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(FORMAT_THREADS) as pool:
        ahead = deque()
        for arrs in blocks:
            ahead.append(pool.submit(format_csv_block, arrs, dec))
            if len(ahead) > FORMAT_THREADS:
                yield ahead.popleft().result()
        while ahead:
            yield ahead.popleft().result()


def format_csv(columns: dict, precision: dict | None = None) -> str:
    """Columns (name -> 1-D array) as CSV text, ``%.{p}f`` per value; NaN is written as ``nan``.

    Parameters
    ----------
    columns : dict of str to numpy.ndarray
        Equal-length columns in output order.
    precision : dict of str to int, optional
        Decimals per column (default: ``t`` 6, others 4).
    """
    return b"".join(csv_blocks(columns, precision)).decode()


def parquet_table(columns: dict):
    """A pyarrow Table of float64 columns (no formatting, NaN kept as NaN)."""
    try:
        from .io.arrow import load_pyarrow

        pa = load_pyarrow()
    except ImportError:
        from .errors import UserError
        raise UserError("writing Parquet needs pyarrow; pip install 'ecompass[parquet]'") from None
    return pa.table({k: pa.array(np.asarray(v, np.float64)) for k, v in columns.items()})


def is_parquet(path: str) -> bool:
    """Does ``path`` ask for Parquet (``.parquet`` or ``.pq``)?"""
    return path.lower().endswith((".parquet", ".pq"))


def write_table(path: str, columns: dict, precision: dict | None = None, inputs: tuple = ()) -> None:
    """Write columns to ``path`` atomically: Parquet by extension, else CSV text (``-``: stdout).

    Parameters
    ----------
    path : str
        Output file; ``.parquet``/``.pq`` gives typed float64 columns, anything
        else CSV with ``precision`` decimals.
    columns : dict of str to numpy.ndarray
        Equal-length columns in output order.
    precision : dict of str to int, optional
        CSV decimals per column (default: ``t`` 6, others 4).
    inputs : tuple of str
        Input paths; writing over any of them is refused.
    """
    with stream_writer(path, inputs, precision) as write:
        write(columns)


class stream_writer:
    """Write a table of many column chunks to ``path`` atomically: ``with stream_writer(p) as write: write(cols)``.

    CSV (header once, then each chunk's rows) or, for ``.parquet``/``.pq``,
    one Parquet row group per chunk. The file appears only when the block
    ends without an error.

    Parameters
    ----------
    path : str
        Output file or ``-`` (stdout, CSV).
    inputs : tuple of str
        Input paths the output must not overwrite.
    precision : dict of str to int, optional
        CSV decimals per column (default: ``t`` 6, others 4).
    """

    def __init__(self, path: str, inputs: tuple = (), precision: dict | None = None):
        from .atomic import open_output

        self.path = path
        self.precision = precision
        self._file = open_output(path, binary=True, inputs=inputs)
        self._f = None
        self._pq = None
        self._header = True

    def __enter__(self):
        self._f = self._file.__enter__()
        return self.write

    def write(self, columns: dict) -> None:
        if is_parquet(self.path):
            table = parquet_table(columns)
            if self._pq is None:
                import pyarrow.parquet as pq

                # No dictionary pages: measured float columns hardly repeat, and trying the dictionary
                # first took a third of the write (10^6 rows: 0.27 -> 0.18 s of CPU).
                self._pq = pq.ParquetWriter(self._f, table.schema, use_dictionary=False)
            self._pq.write_table(table)
            return
        for block in csv_blocks(columns, self.precision, header=self._header):
            self._f.write(block)
        self._header = False

    def write_rows(self, n: int, fill, rows: int = None) -> None:
        """Write ``n`` rows that ``fill`` computes block by block, formatting each while the next is computed.

        Parameters
        ----------
        n : int
            Rows.
        fill : callable
            ``fill(start, stop, slot)`` returns the columns of rows ``start:stop`` (name -> 1-D array,
            in output order, the same names every call). The arrays may be the buffers of ``slot``
            (an int), reused only when that slot is given again: by then its rows are formatted.
        rows : int, optional
            Rows per block (default :data:`PIPE_ROWS`).

        Notes
        -----
        CSV: block ``k`` is formatted on one of :data:`FORMAT_THREADS` threads (the compiled kernel lets
        go of the GIL) while ``fill`` computes block ``k + 1`` in the caller's thread; the text is that
        of :meth:`write` of all the rows at once, since each row is formatted on its own. Parquet: one
        call ``fill(0, n, 0)``, written as :meth:`write` writes it (one row group).
        """
        rows = PIPE_ROWS if rows is None else max(1, int(rows))
        if is_parquet(self.path) or n <= rows:
            self.write(fill(0, n, 0))
            return
        first = fill(0, rows, 0)
        dec = decimals_for(list(first), self.precision)
        if self._header:
            self._f.write((",".join(first) + "\n").encode())
            self._header = False
        slots = FORMAT_THREADS + 1           # _formatted takes a block only once the slot's last one is done

        def blocks():
            yield list(first.values())
            for i, start in enumerate(range(rows, n, rows), 1):
                yield list(fill(start, min(n, start + rows), i % slots).values())
        for text in _formatted(blocks(), dec):
            self._f.write(text)

    def __exit__(self, exc_type, exc, tb):
        if self._pq is not None:
            try:
                self._pq.close()
            except BaseException as e:         # the file is incomplete: drop it, then report
                self._file.__exit__(type(e), e, e.__traceback__)
                raise
        return self._file.__exit__(exc_type, exc, tb)
