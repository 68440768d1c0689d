"""Export a calibration to other tools' conventions.

One module per target; each has ``to_text(cal, **options) -> Export``,
``parse(text) -> numbers`` (read an export back), ``apply_target(numbers,
raw)`` (the target's own documented equation, used by the round-trip tests)
and ``from_numbers(numbers) -> (offset, matrix)`` (the target's values in
ecompass's ``m = matrix (raw - offset)`` form, in the target's units and
axes). :func:`to_calibration` turns those back into an ecompass calibration.

========================  ===============================================  ======  =======
target                    equation                                         units   axes
========================  ===============================================  ======  =======
json                      M (raw - b)                                      G       body
c-header                  M (raw - offset)                                 file    body
px4-params                S (raw - ofs), S symmetric                       G       sensor
ardupilot-params          D scale (raw + ofs), D symmetric, ofs = -b       mG      body
motioncal                 invW (raw - V), 6-value symmetric invW           uT      sensor
fusion                    softIronMatrix (m - hardIronOffset)              file    sensor
matlab                    (D - b) A, row vectors, A = M'                   file    sensor
nxp                       invW (Bp - V)                                    uT      body
========================  ===============================================  ======  =======

"sensor" axes are the file's magnetometer columns before the calibration's
``mag_axes`` map, where a target applies its calibration before its own
rotation; "body" axes are ecompass's.
"""
from __future__ import annotations

import importlib

import numpy as np

from ..calfile import Calibration
from ..errors import UserError
from ..names import EXPORT_TARGETS
from .common import Export, gauss_per_unit

#: Target name -> module (in :mod:`ecompass.names`, which the command line reads without numpy).
TARGETS = EXPORT_TARGETS


def target(name: str):
    """The module of export target ``name``."""
    if name not in TARGETS:
        raise UserError(f"--to {name!r}: use one of {', '.join(TARGETS)}")
    return importlib.import_module(f"{__name__}.{TARGETS[name]}")


def export(cal: Calibration, to: str, units: str | None = None, axes: str | None = None,
           instance: int = 0, lang: str | None = None) -> Export:
    """Export ``cal`` to target ``to``.

    Parameters
    ----------
    cal : Calibration
    to : str
        A key of :data:`TARGETS`.
    units : str, optional
        Magnetometer units for targets that take any (c-header, fusion,
        matlab); default: the units of the calibrated file.
    axes : {"body", "sensor"}, optional
        Default: the target's own (see the module table).
    instance : int
        Sensor slot for px4-params (0..3) and ardupilot-params (0..2).
    lang : {"c", "python"}, optional
        Snippet language for fusion.
    """
    mod = target(to)
    if lang is not None and to != "fusion":
        raise UserError(f"--lang is for --to fusion only (not {to})")
    if instance and to not in ("px4-params", "ardupilot-params"):
        raise UserError(f"--instance is for px4-params and ardupilot-params only (not {to})")
    return mod.to_text(cal, units=units, axes=axes, instance=instance, lang=lang)


def to_calibration(to: str, numbers: dict, units: str, axes_map=None):
    """A target's values as ecompass ``(offset_gauss, matrix)`` in body axes.

    Parameters
    ----------
    to : str
        Target name.
    numbers : dict
        The target's values (from ``parse`` or ``Export.numbers``).
    units : str
        Units of the values.
    axes_map : numpy.ndarray, shape (3, 3), optional
        ``body = P @ target_axes`` (identity when ``None``).

    Returns
    -------
    offset : numpy.ndarray, shape (3,)
        Gauss, body axes.
    matrix : numpy.ndarray, shape (3, 3)
    """
    b, m = target(to).from_numbers(numbers)
    p = np.eye(3) if axes_map is None else np.asarray(axes_map, float)
    return p @ b * gauss_per_unit(units), p @ m @ p.T


__all__ = ["Export", "TARGETS", "export", "target", "to_calibration"]
