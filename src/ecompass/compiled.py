"""The compiled column kernels (``c/host/columns.c``, ``c/host/fixed_text.c``), loaded with ctypes.

They are built at install into the package as the file ``_columns`` plus the
interpreter's extension suffix (``setup.py``; a plain C library, not a Python
module). Where there was no C compiler the build is skipped, :func:`columns`
returns None and the callers run their numpy code, which gives the same
numbers. ``ECOMPASS_NO_COMPILED=1`` in the environment forces the numpy code.
"""
from __future__ import annotations

import ctypes
import importlib.machinery
import os

_P = ctypes.c_void_p
_N = ctypes.c_size_t
_S = ctypes.c_ssize_t
_D = ctypes.c_double

_SIGNATURES = {
    "ecompass_heading_args": [_N, _P, _S, _P, _S, _D, _P, _P],
    "ecompass_attitude_args": [_N, _P, _S, _P, _S, _D, _D, _P, _P, _P, _P, _P],
    "ecompass_heading_finish": [_N, _D, _P],
    "ecompass_attitude_finish": [_N, _D, _P, _P, _P],
    "ecompass_triad_quaternion": [_N, _P, _S, _P, _S, ctypes.c_int, _P],
    "ecompass_fixed_csv": ([_N, _N, _P, _P, _P], _S),
    "ecompass_row_norms": [_N, _P, _S, _P],
    "ecompass_subtract_rows": [_N, _P, _S, _P, _P],
    "ecompass_row_max_abs": [_N, _P, _S, _P],
}
#: Kernels a build of older sources lacks: only their own callers fall back to numpy
#: (:func:`kernel`), the others keep running compiled.
_OPTIONAL = {
    "ecompass_fit_residuals": ([_N, _P, _N, _P, _P, _P, _P, _P], None),
    "ecompass_fit_jacobian": ([_N, _P, _N, _P, _P, _P, _N, _P, _P, _P], ctypes.c_int),
    "ecompass_quat_normalise": ([_N, _P, _P], None),
    "ecompass_quat_enu_to_ned": ([_N, _P, _P, _P], None),
    "ecompass_quat_normalise_columns": ([_N, _P, _P, _P, _P, _P], None),
    "ecompass_quat_interp": ([_N, _P, _N, _P, _P, _P, _P], None),
    "ecompass_quat_matrices": ([_N, _P, _P, _P], None),
    "ecompass_azimuth_directions": ([_N, _P, _P, _P, _P, _P, _P], None),
    "ecompass_azimuth_arguments": ([_N, _P, _P, _P, _P, _P, _P, _P], None),
    "ecompass_fused_attitude_args": ([_N, _P, _P, ctypes.c_int, _D, _D, _P, _P, _P, _P, _P, _P, _P, _P], None),
    "ecompass_fused_attitude_finish": ([_N, _D, _P, _P, _P, _P, _P], None),
    "ecompass_block_means": ([_N, _N, _P, _D, _P], None),
    "ecompass_trapezoid_cumsum": ([_N, _P, _P, _P], None),
    "ecompass_window_means": ([_N, _P, _N, _P, _P], None),
    "ecompass_lag_squares": ([_N, _P, _N, _P, _N, _P, _P, _P], None),
    "ecompass_relative_rotation_args": ([_N, _P, _P, _P, _P], None),
}

_lib: ctypes.CDLL | None | bool = False


def library_path() -> str | None:
    """The built kernel file next to this module, or None when it was not built."""
    here = os.path.dirname(os.path.abspath(__file__))     # os.path: pathlib costs start-up 5-8 ms
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        p = os.path.join(here, f"_columns{suffix}")
        if os.path.isfile(p):
            return p
    return None


def _load() -> ctypes.CDLL | None:
    if os.environ.get("ECOMPASS_NO_COMPILED", "") not in ("", "0"):
        return None
    path = library_path()
    if path is None:
        return None
    try:
        lib = ctypes.CDLL(str(path))
        for name, sig in _SIGNATURES.items():
            argtypes, restype = sig if isinstance(sig, tuple) else (sig, None)
            fn = getattr(lib, name)
            fn.argtypes = argtypes
            fn.restype = restype
    except (OSError, AttributeError):
        return None       # a stale or foreign build: the numpy code is as right, only slower
    for name, (argtypes, restype) in _OPTIONAL.items():
        fn = getattr(lib, name, None)
        if fn is not None:
            fn.argtypes = argtypes
            fn.restype = restype
    return lib


def columns() -> ctypes.CDLL | None:
    """The loaded kernels, or None (numpy fallback); loaded once, on first use."""
    global _lib
    if _lib is False:
        _lib = _load()
    return _lib


def kernel(name: str):
    """The compiled function ``name`` (one of the optional kernels), or None (numpy fallback)."""
    lib = columns()
    return None if lib is None else getattr(lib, name, None)


def address(a) -> int:
    """Address of the first element of a numpy array, for a ``c_void_p`` argument."""
    return a.__array_interface__["data"][0]
