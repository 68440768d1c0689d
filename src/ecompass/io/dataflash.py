"""ArduPilot DataFlash logs (binary ``.bin`` or text ``.log``) via ``pymavlink``.

ArduPilot's conventions: body FRD (x forward, y right, z down), ``IMU``
and ``ACC`` accelerometer as specific force in m/s^2, ``MAG`` in
milligauss, gyro in rad/s, all after the board orientation is applied.

What ``MAG`` holds: ArduPilot logs the field *after* its own correction,
together with the offsets it used. Its correction is (``AP_Compass``)::

    stored = S * k * (raw + COMPASS_OFS) + motor_offset

with ``S`` the soft-iron matrix from ``COMPASS_DIA_*``/``COMPASS_ODI_*``,
``k`` the ``COMPASS_SCALE`` factor and ``motor_offset`` the logged
``MOX..MOZ`` (``MOfsX..`` in older logs). Note the sign: ArduPilot *adds*
its offsets. By default the reader returns the stored, corrected field;
``raw_mag=True`` undoes the correction row by row::

    raw = S^-1 (stored - motor_offset) / k - ofs

using the offsets logged in each ``MAG`` row and ``S``, ``k`` from the
``PARM`` messages (identity and 1 when the log has none).

Messages: ``MAG`` with an ``I`` (instance) column, or ``MAG``/``MAG2``/
``MAG3`` in older logs; ``IMU`` (accelerometer and gyro, instance 0) or,
without it, ``ACC``/``GYR``. ``instance`` selects the compass.
"""
from __future__ import annotations

import contextlib
import io as _io

import numpy as np

from ..errors import UserError
from .align import align, to_recording

CONVENTIONS = {"accel_convention": "specific-force", "accel_units": "m/s2", "mag_units": "mgauss",
               "frame": "z-down", "accel_axes": "x,y,z", "mag_axes": "x,y,z"}

#: DataFlash format character -> numpy type and the multiplier pymavlink applies.
_NP = {"a": ("<i2", (32,)), "b": "<i1", "B": "<u1", "g": "<f2", "h": "<i2", "H": "<u2", "i": "<i4",
       "I": "<u4", "f": "<f4", "d": "<f8", "n": "S4", "N": "S16", "Z": "S64", "c": "<i2", "C": "<u2",
       "e": "<i4", "E": "<u4", "L": "<i4", "M": "<u1", "q": "<i8", "Q": "<u8"}
_MULT = {"c": 0.01, "C": 0.01, "e": 0.01, "E": 0.01, "L": 1e-7}
_CHUNK = 65536


@contextlib.contextmanager
def _quiet(sink: list):
    """Keep pymavlink's bad-header and unknown-type notices off the terminal.

    Its indexer is compiled code that writes to the process's stderr
    directly, so the file descriptors are redirected, not just
    ``sys.stderr``. What was printed is appended to ``sink``.
    """
    import os
    import sys
    import tempfile

    for s in (sys.stdout, sys.stderr):
        try:
            s.flush()
        except Exception:
            pass
    saved = []
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        try:
            for fd in (1, 2):
                try:
                    saved.append((fd, os.dup(fd)))
                    os.dup2(tmp.fileno(), fd)
                except OSError:
                    pass
            with contextlib.redirect_stdout(_io.StringIO()) as o, contextlib.redirect_stderr(_io.StringIO()) as e:
                try:
                    yield
                finally:
                    sink.append(o.getvalue() + e.getvalue())
        finally:
            for fd, dup in saved:
                os.dup2(dup, fd)
                os.close(dup)
            tmp.seek(0)
            sink.append(tmp.read().decode("utf-8", "replace"))


def _first_line(e: BaseException) -> str:
    s = str(e).strip()
    return s.splitlines()[0] if s else type(e).__name__


def _open(path: str):
    try:
        from pymavlink import DFReader
    except ImportError:
        raise UserError(f"{path}: reading ArduPilot logs needs pymavlink; pip install 'ecompass[ardupilot]'") from None
    with open(path, "rb") as f:
        head = f.read(8000)
    binary = head[:2] == b"\xa3\x95"
    if not binary and b"FMT," not in head:
        raise UserError(f"{path}: not an ArduPilot DataFlash log: it starts with neither the binary message "
                        "header (A3 95) nor text FMT lines")
    printed = []
    try:
        with _quiet(printed):
            if binary:
                reader = DFReader.DFReader_binary(path, zero_time_base=True)
            else:
                reader = DFReader.DFReader_text(path, zero_time_base=True)
    except Exception as e:  # pymavlink raises bare Exceptions, struct and mmap errors on bad files
        raise UserError(f"{path}: not a readable ArduPilot DataFlash log ({_first_line(e)})") from None
    return reader, binary, "".join(printed)


@contextlib.contextmanager
def _decoding(path: str, reader):
    """Close ``reader`` however decoding ends; pymavlink's own failures become one line."""
    try:
        yield
    except UserError:
        raise
    except Exception as e:  # pymavlink raises bare Exceptions, struct and mmap errors on bad files
        raise UserError(f"{path}: cannot decode the DataFlash messages ({_first_line(e)}); "
                        "the log is truncated or corrupt") from None
    finally:
        try:
            reader.close()
        except Exception:
            pass


def _dtype(fmt):
    fields = []
    for name, ch in zip(fmt.columns, fmt.format):
        spec = _NP[ch]
        fields.append((name, spec[0], spec[1]) if isinstance(spec, tuple) else (name, spec))
    return np.dtype(fields)


def _table_binary(reader, name: str) -> dict | None:
    """All messages of type ``name`` as column arrays, read straight from the log with numpy."""
    tid = reader.name_to_id.get(name)
    if tid is None:
        return None
    fmt = reader.formats[tid]
    dt = _dtype(fmt)
    if dt.itemsize + 3 != fmt.len:
        raise ValueError(f"{name}: FMT length {fmt.len} does not match its format {fmt.format!r}")
    offs = np.asarray(reader.offsets[tid], dtype=np.int64)
    offs = offs[offs + fmt.len <= reader.data_len]          # a message cut by the end of the file
    if offs.size == 0:
        return None
    buf = np.frombuffer(reader.data_map, dtype=np.uint8)
    span = np.arange(3, fmt.len)
    parts = [buf[offs[i:i + _CHUNK, None] + span].copy().view(dt).reshape(-1) for i in range(0, offs.size, _CHUNK)]
    rec = np.concatenate(parts)
    out = {}
    for col, ch in zip(fmt.columns, fmt.format):
        v = rec[col]
        if ch in _MULT:
            v = v * _MULT[ch]
        out[col] = v
    return out


def _table_text(reader, name: str) -> dict | None:
    """The same for a text log, message by message."""
    if name not in reader.name_to_id and name not in getattr(reader, "formats", {}):
        return None
    reader.rewind()
    rows = []
    while True:
        m = reader.recv_match(type=name)
        if m is None:
            break
        rows.append(m.to_dict())
    if not rows:
        return None
    cols = [c for c in rows[0] if c != "mavpackettype"]
    out = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        try:
            out[c] = np.asarray(vals, dtype=float)
        except (TypeError, ValueError):
            out[c] = np.asarray(vals, dtype=object)
    return out


def _time_s(tab: dict, name: str, path: str) -> np.ndarray:
    if "TimeUS" in tab:
        return np.asarray(tab["TimeUS"], dtype=float) * 1e-6
    if "TimeMS" in tab:
        return np.asarray(tab["TimeMS"], dtype=float) * 1e-3
    raise UserError(f"{path}: {name} messages have no TimeUS or TimeMS column")


def _vec(tab: dict, cols) -> np.ndarray | None:
    if not all(c in tab for c in cols):
        return None
    return np.column_stack([np.asarray(tab[c], dtype=float) for c in cols])


def _params(tab: dict | None) -> dict:
    """First value of each parameter in the ``PARM`` messages."""
    out = {}
    if not tab or "Name" not in tab or "Value" not in tab:
        return out
    for n, v in zip(tab["Name"], tab["Value"]):
        key = n.decode("ascii", "replace").rstrip("\x00") if isinstance(n, bytes) else str(n)
        out.setdefault(key, float(v))
    return out


def _soft_iron(params: dict, inst: int):
    """``S`` and ``k`` of compass ``inst`` from the parameters (identity and 1 when absent)."""
    sfx = "" if inst == 0 else str(inst + 1)
    dia = [params.get(f"COMPASS_DIA{sfx}_{a}", 1.0) for a in "XYZ"]
    odi = [params.get(f"COMPASS_ODI{sfx}_{a}", 0.0) for a in "XYZ"]
    dia = [1.0 if d == 0 else d for d in dia]          # ArduPilot treats all-zero diagonals as 1
    s = np.array([[dia[0], odi[0], odi[1]], [odi[0], dia[1], odi[2]], [odi[1], odi[2], dia[2]]])
    k = params.get(f"COMPASS_SCALE{sfx}", 0.0)
    return s, (k if k > 0 else 1.0)


def read_dataflash(path: str, instance: int | None = None, raw_mag: bool = False, **_ignored):
    """Read an ArduPilot DataFlash log.

    Parameters
    ----------
    path : str
        ``.bin`` (binary) or ``.log`` (text) log.
    instance : int, optional
        Compass instance (0 = the first, ``MAG``); default 0.
    raw_mag : bool
        Undo ArduPilot's compass correction (see the module notes) instead
        of returning the stored, corrected field.

    Returns
    -------
    Recording
        One row per ``MAG`` sample; accelerometer in m/s^2, magnetometer in
        milligauss, gyro in rad/s.
    """
    inst = 0 if instance is None else int(instance)
    reader, binary, printed = _open(path)
    table = _table_binary if binary else _table_text
    notes, warnings = [], []
    if not [n for n in getattr(reader, "name_to_id", {}) if n != "FMT"]:
        raise UserError(f"{path}: no message definitions (FMT) in the log; the file is corrupt or cut at its start")
    if binary:
        offsets = getattr(reader, "offsets", [[]] * 256)
        ends = [offsets[t][-1] + reader.formats[t].len for t in range(256) if offsets[t] and t in reader.formats]
        if ends and max(ends) > reader.data_len:
            warnings.append("the log ends early: it is cut in the middle of a message (truncated); the complete "
                            "messages before the cut are used")
            notes.append(warnings[-1])
    bad = [ln.strip() for ln in printed.splitlines() if "bad header" in ln or "unknown msg type" in ln]
    if bad:
        notes.append(f"the log holds corrupt bytes ({len(bad)} notices from pymavlink, first: {bad[0]}); "
                     "messages after an unknown type are lost")
    with _decoding(path, reader):
        with _quiet([]):
            mag_all = table(reader, "MAG")
            if mag_all is not None and "I" in mag_all:
                sel = np.asarray(mag_all["I"]).astype(int) == inst
                mag_tab = {k: np.asarray(v)[sel] for k, v in mag_all.items()}
                mag_name = f"MAG[I={inst}]"
                have = sorted(set(np.asarray(mag_all["I"]).astype(int).tolist()))
            else:
                mag_name = "MAG" if inst == 0 else f"MAG{inst + 1}"
                mag_tab = table(reader, mag_name)
                have = [i for i, n in enumerate(("MAG", "MAG2", "MAG3")) if n in reader.name_to_id]
            imu_tab = table(reader, "IMU")
            imu_name = "IMU"
            if imu_tab is not None and "I" in imu_tab:
                sel = np.asarray(imu_tab["I"]).astype(int) == 0
                imu_tab = {k: np.asarray(v)[sel] for k, v in imu_tab.items()}
                imu_name = "IMU[I=0]"
            gyr_tab = None
            if imu_tab is None or not len(imu_tab.get("AccX", [])):
                for acc_name, gyr_name in (("ACC", "GYR"), ("ACC1", "GYR1")):
                    imu_tab = table(reader, acc_name)
                    if imu_tab is not None:
                        if "I" in imu_tab:
                            imu_tab = {k: np.asarray(v)[np.asarray(imu_tab["I"]).astype(int) == 0]
                                       for k, v in imu_tab.items()}
                        imu_name = acc_name
                        gyr_tab = table(reader, gyr_name)
                        if gyr_tab is not None and "I" in gyr_tab:
                            gyr_tab = {k: np.asarray(v)[np.asarray(gyr_tab["I"]).astype(int) == 0]
                                       for k, v in gyr_tab.items()}
                        break
            params = _params(table(reader, "PARM"))

    if mag_tab is None or len(next(iter(mag_tab.values()), [])) == 0:
        if mag_all is None and "MAG" not in reader.name_to_id:
            raise UserError(f"{path}: no MAG messages in the log (truncated, or compass logging is off; "
                            "set LOG_BITMASK to include COMPASS)")
        raise UserError(f"{path}: no compass instance {inst} (the log has instances "
                        f"{', '.join(map(str, have)) or 'none'}); pass one of those with --instance")
    if imu_tab is None or "AccX" not in imu_tab or len(imu_tab["AccX"]) == 0:
        raise UserError(f"{path}: no IMU or ACC messages in the log (truncated, or IMU logging is off)")

    t_mag = _time_s(mag_tab, mag_name, path)
    stored = _vec(mag_tab, ["MagX", "MagY", "MagZ"])
    if stored is None:
        raise UserError(f"{path}: {mag_name} messages have no MagX, MagY, MagZ columns")
    if "Health" in mag_tab:
        # ArduPilot marks samples it distrusts; they are not readings to calibrate on.
        bad = np.asarray(mag_tab["Health"], dtype=float) == 0
        if bad.any():
            stored = stored.copy()
            stored[bad] = np.nan
            notes.append(f"{int(bad.sum())} {mag_name} samples flagged unhealthy (Health=0) dropped as not readings")
    ofs = _vec(mag_tab, ["OfsX", "OfsY", "OfsZ"])
    mot = _vec(mag_tab, ["MOX", "MOY", "MOZ"])
    if mot is None:
        mot = _vec(mag_tab, ["MOfsX", "MOfsY", "MOfsZ"])
    if raw_mag:
        if ofs is None:
            raise UserError(f"{path}: {mag_name} has no OfsX/OfsY/OfsZ columns, so the raw field cannot be "
                            "recovered; read the stored field instead")
        s, k = _soft_iron(params, inst)
        # The log's own parameters can be anything; a matrix that cannot be inverted has no raw field.
        cond = np.linalg.cond(s) if np.all(np.isfinite(s)) else np.inf
        if not np.isfinite(cond) or cond > 1e8 or not np.isfinite(k):
            sfx = "" if inst == 0 else str(inst + 1)
            raise UserError(f"{path}: --ardupilot-raw: the log's COMPASS_DIA{sfx}_*/COMPASS_ODI{sfx}_* parameters "
                            f"give a singular soft-iron matrix (condition number {cond:.3g}: "
                            f"{np.round(s, 4).tolist()}), so the raw field cannot be recovered; "
                            "drop --ardupilot-raw to use the stored field")
        m = stored - (0.0 if mot is None else mot)
        mag = np.linalg.solve(s, m.T).T / k - ofs
        notes.append(f"magnetometer: {mag_name}, raw field recovered as S^-1 (stored - motor offsets) / k - offsets "
                     "(ArduPilot adds its offsets: stored = S k (raw + ofs) + motor); "
                     f"S from COMPASS_DIA/ODI = {np.round(s, 4).tolist()}, k = {k:g}")
    else:
        mag = stored
        o = "" if ofs is None else \
            f" (offsets in the log: {np.round(np.nanmedian(ofs, axis=0), 1).tolist()} mG, which ArduPilot adds)"
        notes.append(f"magnetometer: {mag_name}, the field as ArduPilot stored it, already corrected by its own "
                     f"calibration{o}; raw = stored - offsets is available with --ardupilot-raw")

    t_imu = _time_s(imu_tab, imu_name, path)
    acc = _vec(imu_tab, ["AccX", "AccY", "AccZ"])
    gyro = _vec(imu_tab, ["GyrX", "GyrY", "GyrZ"])
    if "AH" in imu_tab:
        bad = np.asarray(imu_tab["AH"], dtype=float) == 0
        if bad.any():
            acc = acc.copy()
            acc[bad] = np.nan
            notes.append(f"{int(bad.sum())} {imu_name} samples with an unhealthy accelerometer (AH=0) dropped")
    if gyro is None and gyr_tab is not None:
        g = _vec(gyr_tab, ["GyrX", "GyrY", "GyrZ"])
        if g is not None:
            tg = _time_s(gyr_tab, "GYR", path)
            o = np.argsort(tg, kind="stable")
            gyro = np.column_stack([np.interp(t_imu, tg[o], g[o, j], left=np.nan, right=np.nan) for j in range(3)])
    notes.append(f"accelerometer{' and gyro' if gyro is not None else ''}: {imu_name} (body frame, m/s^2)")
    al = align(t_mag, mag, t_imu, acc, gyro)
    info = {"format_detail": "ArduPilot DataFlash " + ("binary" if binary else "text"),
            "topics": {"mag": mag_name, "accel": imu_name},
            "mag_values": "raw" if raw_mag else "stored (corrected)",
            "compass_instances": have, "notes": notes, "warnings": warnings}
    return to_recording(path, "dataflash", al, CONVENTIONS, info)
