"""The calibration file: JSON, self-describing, validated on load.

Example (abridged)::

    {
      "format": "ecompass-calibration",
      "version": 1,
      "model": "full",
      "apply": "m_cal = M (m_raw - b)",
      "offset": [0.01, -0.02, 0.03],
      "matrix": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
      "units": {"offset": "gauss", "field_strength": "gauss", "input": "gauss after unit conversion"},
      "conventions": {"accel_convention": "specific-force", "mag_units": "gauss", ...},
      "field_strength": 0.43, "residual_pct": 0.8, "samples": 5000,
      "created": "2026-12-12T17:00:00Z", "tool": "ecompass 0.1.0"
    }
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from datetime import datetime, timezone

import numpy as np

from . import __version__
from .atomic import write_text
from .conventions import AccelConvention, AccelUnits, Conventions, Frame, MagUnits, parse_axes
from .errors import UserError

FORMAT = "ecompass-calibration"
VERSION = 1
APPLY = "m_cal = M (m_raw - b), m_raw in body axes and Gauss after the recorded axis map and unit conversion"


@dataclass
class Calibration:
    """A calibration and everything needed to use it correctly.

    Attributes
    ----------
    offset : numpy.ndarray, shape (3,)
        Hard iron ``b``, Gauss, body axes.
    matrix : numpy.ndarray, shape (3, 3)
        ``M`` (soft iron, and alignment where fitted), dimensionless.
    model : str
    conventions : Conventions
    field_strength : float
        Gauss.
    residual_pct : float
    samples : int
    quality : dict
        Quality report (free-form, JSON-serialisable).
    extra : dict
        Model details (for example the 2-D ``theta`` and ``scale_factor``).
    """

    offset: np.ndarray
    matrix: np.ndarray
    model: str
    conventions: Conventions
    field_strength: float
    residual_pct: float
    samples: int
    quality: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    created: str = ""
    tool: str = ""

    def to_dict(self) -> dict:
        return {
            "format": FORMAT,
            "version": VERSION,
            "model": self.model,
            "apply": APPLY,
            "offset": [float(x) for x in self.offset],
            "matrix": [[float(x) for x in row] for row in np.asarray(self.matrix)],
            "units": {"offset": "gauss", "field_strength": "gauss", "matrix": "dimensionless"},
            "conventions": self.conventions.to_dict(),
            "field_strength": float(self.field_strength),
            "residual_pct": float(self.residual_pct),
            "samples": int(self.samples),
            "quality": _jsonable(self.quality),
            "details": _jsonable(self.extra),
            "created": self.created or datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "tool": self.tool or f"ecompass {__version__}",
        }


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def dumps(cal: Calibration) -> str:
    return json.dumps(cal.to_dict(), indent=2) + "\n"


def save(cal: Calibration, path: str, inputs: tuple = ()) -> None:
    """Write ``cal`` as JSON to ``path`` (atomically; ``-`` is stdout)."""
    write_text(path, dumps(cal), inputs)


def _need(d, key, path, kind):
    if key not in d:
        raise UserError(f"{path}: field '{key}' is missing; re-create the file with ecompass calibrate")
    v = d[key]
    if kind == "vec3":
        arr = np.asarray(v, dtype=object)
        try:
            arr = np.asarray(v, float)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
            raise UserError(f"{path}: field '{key}' must be a list of 3 finite numbers")
        return arr
    if kind == "mat3":
        try:
            arr = np.asarray(v, float)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.shape != (3, 3) or not np.all(np.isfinite(arr)):
            raise UserError(f"{path}: field '{key}' must be a 3x3 list of finite numbers")
        if abs(np.linalg.det(arr)) < 1e-12:
            raise UserError(f"{path}: field '{key}' is a singular matrix; re-run ecompass calibrate")
        return arr
    return v


def from_dict(d: dict, path: str = "<calibration>") -> Calibration:
    """Validate a parsed calibration file and build a :class:`Calibration`."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise UserError(f"{path}: not an ecompass calibration file (field 'format' must be '{FORMAT}')")
    ver = d.get("version")
    if not isinstance(ver, int) or ver > VERSION or ver < 1:
        raise UserError(f"{path}: calibration file version {ver!r} is not supported by this ecompass "
                        f"(supports 1..{VERSION}); upgrade ecompass or re-create the file")
    offset = _need(d, "offset", path, "vec3")
    matrix = _need(d, "matrix", path, "mat3")
    model = _need(d, "model", path, None)
    conv_d = d.get("conventions", {})
    if not isinstance(conv_d, dict):
        raise UserError(f"{path}: field 'conventions' must be an object")
    conv = Conventions()
    checks = {"accel_convention": AccelConvention, "mag_units": MagUnits, "accel_units": AccelUnits,
              "frame": Frame}
    for k, v in conv_d.items():
        if not hasattr(conv, k) or k == "detected":
            raise UserError(f"{path}: unknown convention '{k}' in field 'conventions'")
        if k in checks:
            try:
                checks[k](v)
            except ValueError:
                allowed = "|".join(e.value for e in checks[k])
                raise UserError(f"{path}: conventions.{k} = {v!r}; use one of {allowed}") from None
        if k in ("accel_axes", "mag_axes"):
            try:
                parse_axes(v)
            except UserError:
                raise UserError(f"{path}: conventions.{k} = {v!r} is not an axis map like x,y,z") from None
        setattr(conv, k, v)
    try:
        fs = float(d.get("field_strength", float("nan")))
        rp = float(d.get("residual_pct", float("nan")) if d.get("residual_pct") is not None else float("nan"))
        n = int(d.get("samples", 0))
    except (TypeError, ValueError):
        raise UserError(f"{path}: field_strength, residual_pct and samples must be numbers") from None
    return Calibration(offset=offset, matrix=matrix, model=str(model), conventions=conv,
                       field_strength=fs, residual_pct=rp, samples=n,
                       quality=d.get("quality") or {}, extra=d.get("details") or {},
                       created=str(d.get("created", "")), tool=str(d.get("tool", "")))


def load(path: str) -> Calibration:
    """Read and validate a calibration file; any problem is a one-line :class:`UserError`."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
    except FileNotFoundError:
        raise UserError(f"{path}: calibration file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{path}: cannot read calibration file ({e})") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise UserError(f"{path}: line {e.lineno}: not valid JSON ({e.msg}); "
                        "re-create it with ecompass calibrate") from None
    return from_dict(d, path)
