"""MATLAB ``.mat`` files: v5/v7 via ``scipy.io``, v7.3 (HDF5) via ``h5py`` (the ``matlab`` extra).

Two layouts are taken:

* named variables, one N x 3 matrix per sensor (BROAD's ``imu_acc``,
  ``imu_gyr``, ``imu_mag``), with either a time vector or a scalar sample
  rate (BROAD's ``sampling_rate``, Hz);
* one N x 6, 7, 9 or 10 matrix (column order as for a table without a
  header: see :mod:`ecompass.io.columns`).

Variables are found by name (see :data:`NAMES`), or named with the
``variables`` option (``--mat-vars acc=A,mag=M,gyr=G,t=T,rate=R`` or
``data=X`` on the command line). MATLAB fixes no units: they are detected
like a CSV's.
"""
from __future__ import annotations

import numpy as np

from ..errors import UserError
from ..recording import Recording
from . import columns as C

#: Quantity -> variable names tried, in canonical form (see :func:`ecompass.io.columns.canonical`).
NAMES = {
    "acc": ["imuacc", "acc", "accel", "accelerometer", "acceleration", "a"],
    "mag": ["imumag", "mag", "magn", "magnetometer", "magneticfield", "m"],
    "gyr": ["imugyr", "gyr", "gyro", "gyroscope", "omega", "w"],
    "t": ["t", "time", "times", "timestamp", "imutime"],
    "rate": ["samplingrate", "samplerate", "rate", "fs", "freq", "frequency"],
}
KEYS = ("acc", "mag", "gyr", "t", "rate", "data")
_HDF5 = b"\x89HDF\r\n\x1a\n"


def parse_variables(spec: str | dict | None, path: str = "") -> dict:
    """``"acc=imu_acc,mag=imu_mag"`` -> ``{"acc": "imu_acc", "mag": "imu_mag"}``.

    Parameters
    ----------
    spec : str or dict or None
        The ``--mat-vars`` text (or a dict already).
    path : str
        File, for messages.
    """
    if spec is None:
        return {}
    if isinstance(spec, dict):
        items = spec.items()
    else:
        items = []
        for part in str(spec).split(","):
            key, eq, name = part.partition("=")
            if not eq or not key.strip() or not name.strip():
                raise UserError(f"--mat-vars {spec!r}: give KEY=VARIABLE pairs separated by commas, "
                                f"KEY one of {', '.join(KEYS)} (for example acc=imu_acc,mag=imu_mag,rate=fs)")
            items.append((key.strip(), name.strip()))
    out = {}
    for key, name in items:
        if key not in KEYS:
            raise UserError(f"--mat-vars: unknown key {key!r}; use {', '.join(KEYS)}")
        out[key] = name
    return out


def _load(path: str) -> tuple[dict, str]:
    """``{name: numpy array}`` of the file's numeric variables, and the version read."""
    with open(path, "rb") as f:
        head = f.read(520)
    if head[512:520] == _HDF5 or head[:8] == _HDF5:
        try:
            import h5py
        except ImportError:
            raise UserError(f"{path}: a MATLAB v7.3 (HDF5) file needs h5py; pip install 'ecompass[matlab]', "
                            "or save it in MATLAB with save(..., '-v7')") from None
        out = {}
        try:
            with h5py.File(path, "r") as h:
                for name, obj in h.items():
                    if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "iuf" and not name.startswith("#"):
                        # MATLAB is column-major: an N x 3 matrix is stored as 3 x N.
                        out[name] = np.asarray(obj[()]).T
                    elif isinstance(obj, h5py.Dataset):
                        out[name] = np.asarray([], dtype=object)
        except OSError as e:
            raise UserError(f"{path}: not a readable MATLAB v7.3 file ({str(e).splitlines()[0][:100]})") from None
        return out, "v7.3"
    if not head.startswith(b"MATLAB 5.0 MAT-file"):
        raise UserError(f"{path}: not a MATLAB .mat file (no 'MATLAB 5.0 MAT-file' or v7.3 HDF5 header); "
                        "save it with MATLAB's save or scipy.io.savemat")
    import scipy.io

    try:
        raw = scipy.io.loadmat(path, squeeze_me=False, struct_as_record=True, mat_dtype=False)
    except Exception as e:  # scipy raises ValueError, TypeError, MatReadError on corrupt files
        raise UserError(f"{path}: not a readable MATLAB file ({type(e).__name__}: "
                        f"{str(e).splitlines()[0][:100] if str(e) else ''})") from None
    return {k: v for k, v in raw.items() if not k.startswith("__")}, "v5"


def _pick(found: dict, key: str, given: dict) -> str | None:
    if key in given:
        return given[key]
    by_canon = {C.canonical(n): n for n in found}
    return next((by_canon[c] for c in NAMES[key] if c in by_canon), None)


def _matrix(path: str, found: dict, name: str, cols: int | tuple) -> np.ndarray:
    """Variable ``name`` as a float array with ``cols`` columns (1 means a vector)."""
    if name not in found:
        raise UserError(f"{path}: no variable {name!r} (variables: {C.short_list(sorted(found))}); "
                        "name them with --mat-vars")
    v = np.asarray(found[name])
    C.check_numeric(path, name, v.dtype, what="variable")
    v = v.astype(float)
    want = (cols,) if isinstance(cols, int) else cols
    if want == (1,):
        if v.size and (v.ndim == 1 or min(v.shape) == 1):
            return v.reshape(-1)
        raise UserError(f"{path}: variable {name!r} has shape {v.shape}; expected a vector")
    if v.ndim == 2 and v.shape[1] not in want and v.shape[0] in want:
        v = v.T          # stored 3 x N
    if v.ndim != 2 or v.shape[1] not in want:
        raise UserError(f"{path}: variable {name!r} has shape {v.shape}; expected N x "
                        f"{' or '.join(map(str, want))}")
    return v


def read_matlab(path: str, variables: str | dict | None = None, rate: float | None = None,
                **_ignored) -> Recording:
    """Read a MATLAB ``.mat`` file.

    Parameters
    ----------
    path : str
        ``.mat`` file (v5/v7, or v7.3 with h5py).
    variables : str or dict, optional
        Variable names: ``acc``, ``mag``, ``gyr`` (N x 3 each, the file's
        units), ``t`` (N, seconds), ``rate`` (a scalar, Hz), or ``data`` (one
        N x 6/7/9/10 matrix).
    rate : float, optional
        Sample rate, Hz, when the file has neither a time vector nor a rate.
    """
    given = parse_variables(variables, path)
    found, version = _load(path)
    notes = [f"MATLAB {version} file; variables: {C.short_list(sorted(found))}"]
    data_name = given.get("data")
    acc_name = None if data_name else _pick(found, "acc", given)
    mag_name = None if data_name else _pick(found, "mag", given)
    if data_name is None and (acc_name is None or mag_name is None):
        mats = [n for n, v in found.items() if np.asarray(v).ndim == 2 and np.asarray(v).dtype.kind in "iuf"
                and (np.asarray(v).shape[1] in C.LAYOUTS or np.asarray(v).shape[0] in C.LAYOUTS)]
        if len(mats) != 1:
            raise UserError(f"{path}: cannot tell which variables hold the sensors (variables: "
                            f"{C.short_list(sorted(found))}); name them with --mat-vars acc=A,mag=M[,gyr=G,t=T,rate=HZ] "
                            "or --mat-vars data=X for one N x 6/7/9/10 matrix")
        data_name = mats[0]
    if data_name is not None:
        arr = _matrix(path, found, data_name, tuple(C.LAYOUTS))
        cols = C.from_count(path, arr.shape[1], f"variable {data_name!r} has ")
        data = {k: arr[:, j] for k, j in cols.index.items()}
        notes.append(f"samples: variable {data_name} ({arr.shape[0]} x {arr.shape[1]}, columns "
                     f"{' '.join(C.LAYOUTS[arr.shape[1]])})")
    else:
        acc = _matrix(path, found, acc_name, 3)
        mag = _matrix(path, found, mag_name, 3)
        gyr_name = _pick(found, "gyr", given)
        gyr = None if gyr_name is None else _matrix(path, found, gyr_name, 3)
        for name, v in ((mag_name, mag), (gyr_name, gyr)):
            if v is not None and len(v) != len(acc):
                raise UserError(f"{path}: variable {name!r} has {len(v)} rows but {acc_name!r} has {len(acc)}; "
                                "the sensors must share one row per sample")
        data = {"ax": acc[:, 0], "ay": acc[:, 1], "az": acc[:, 2], "mx": mag[:, 0], "my": mag[:, 1], "mz": mag[:, 2]}
        index = {k: j for j, k in enumerate(data)}
        if gyr is not None:
            data.update(gx=gyr[:, 0], gy=gyr[:, 1], gz=gyr[:, 2])
            index.update(gx=6, gy=7, gz=8)
        t_name = _pick(found, "t", given)
        if t_name is not None:
            data["t"] = _matrix(path, found, t_name, 1)
            if len(data["t"]) != len(acc):
                raise UserError(f"{path}: time variable {t_name!r} has {len(data['t'])} values for "
                                f"{len(acc)} samples")
            index["t"] = 9
        cols = C.Columns(index, 1.0, {k: n for k, n in (("t", t_name), ("ax", acc_name), ("mx", mag_name),
                                                        ("gx", gyr_name)) if n})
        notes.append(f"samples: accelerometer {acc_name}, magnetometer {mag_name}"
                     + (f", gyro {gyr_name}" if gyr_name else ", no gyro") + (f", time {t_name}" if t_name else ""))
        rate_name = _pick(found, "rate", given)
        if t_name is None and rate_name is not None:
            r = np.asarray(found[rate_name]).astype(float).reshape(-1) if rate_name in found else np.array([])
            if r.size != 1 or not (np.isfinite(r[0]) and r[0] > 0):
                raise UserError(f"{path}: rate variable {rate_name!r} must be one positive number, Hz")
            if rate is not None and abs(rate - r[0]) > 1e-9 * r[0]:
                raise UserError(f"{path}: --rate {rate:g} disagrees with the file's {rate_name} = {r[0]:g} Hz; "
                                "drop --rate or fix the file")
            rate = float(r[0])
            notes.append(f"time: sample number / {rate:g} Hz (variable {rate_name})")
    if len(data["ax"]) == 0:
        raise UserError(f"{path}: the sensor variables have 0 rows; there is nothing to read")
    t0 = None
    if "t" in cols.index:
        t0 = C.time_origin(path, data["t"])
    rec = C.build(path, "matlab", cols, data, t0, rate, 0, {"format_detail": f"MATLAB {version}", "notes": notes})
    return rec
