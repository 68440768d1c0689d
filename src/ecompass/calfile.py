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
from .conventions import AccelConvention, AccelUnits, Conventions, Frame, MagUnits, parse_axes, parse_scale
from .errors import UserError
from .physical import MAX_ALIGNMENT_DEG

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
    segments : dict or None
        Per-segment calibrations of a log with step changes, with their time
        spans in that log (see :mod:`ecompass.segment_calibration`).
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
    segments: dict | None = None

    def to_dict(self) -> dict:
        d = {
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
        if self.segments:
            d["segments"] = _jsonable(self.segments)
        return d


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


#: Largest condition number of ``M`` accepted: real soft iron and alignment stretch one axis against
#: another by tens of percent, a failed fit or an edited file by orders of magnitude. A matrix past this
#: turns sensor noise on its weakest axis into degrees of heading.
MAX_CONDITION = 100.0
#: Range of the singular values of ``M`` (it maps Gauss to Gauss, so about 1). Only the shape is judged
#: by the condition number; these bounds keep every export finite in float32.
MATRIX_GAIN = (1e-6, 1e6)
#: Largest |offset| accepted, Gauss: Earth's field is below 0.7 G and a sensor that saturates at
#: ±16-50 G cannot have a larger hard iron; far past this, exports do not even compile (1e308 -> inf).
MAX_OFFSET_GAUSS = 100.0
#: Largest rotation in ``M`` (degrees, its polar factor): soft iron is symmetric, and the fitted alignment
#: of the magnetometer to the accelerometer is refused above :data:`ecompass.physical.MAX_ALIGNMENT_DEG`.
#: A matrix edited by hand into a 90 deg turn gave headings 95 deg RMS off on half of BROAD 01's rows, unflagged.
MAX_ROTATION_DEG = MAX_ALIGNMENT_DEG


def rotation_deg(m: np.ndarray) -> float:
    """The angle (degrees) of the rotation ``U V^T`` in ``m = U S V^T`` (the polar factor of ``m``).

    Parameters
    ----------
    m : numpy.ndarray, shape (3, 3)
        A calibration matrix with a positive determinant, dimensionless.
    """
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    # atan2 of sin and cos of the angle: exact near 0 deg, where arccos of the trace is not.
    sin = 0.5 * np.linalg.norm([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return float(np.degrees(np.arctan2(sin, 0.5 * (np.trace(r) - 1.0))))


#: Nesting and size beyond which a calibration file is refused before it is parsed further.
MAX_DEPTH = 32
MAX_BYTES = 16 * 1024 * 1024
MAX_INT_DIGITS = 30


def _is_number(x) -> bool:
    # bool is an int subclass in Python: true/false are not numbers in a calibration.
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _numbers(v, shape, path, key, what):
    def flat(x, depth):
        if depth == len(shape):
            return [x]
        if not isinstance(x, list) or len(x) != shape[depth]:
            raise UserError(f"{path}: field '{key}' must be {what}")
        return [y for item in x for y in flat(item, depth + 1)]

    vals = flat(v, 0)
    for x in vals:
        if not _is_number(x):
            raise UserError(f"{path}: field '{key}' must be {what}; found {json.dumps(x)[:40]}")
    arr = np.array([float(x) for x in vals], float).reshape(shape)
    if not np.all(np.isfinite(arr)):
        raise UserError(f"{path}: field '{key}' must be {what}")
    return arr


def _need(d, key, path, kind):
    if key not in d:
        raise UserError(f"{path}: field '{key}' is missing; re-create the file with ecompass calibrate")
    v = d[key]
    if kind == "vec3":
        arr = _numbers(v, (3,), path, key, "a list of 3 finite numbers")
        if np.max(np.abs(arr)) > MAX_OFFSET_GAUSS:
            raise UserError(f"{path}: field '{key}' = {np.max(np.abs(arr)):.3g} G is beyond any magnetometer's "
                            f"range (limit {MAX_OFFSET_GAUSS:g} G); the file is damaged or not in Gauss; "
                            "re-run ecompass calibrate")
        return arr
    if kind == "mat3":
        arr = _numbers(v, (3, 3), path, key, "a 3x3 list of finite numbers")
        try:
            sv = np.linalg.svd(arr, compute_uv=False)
        except np.linalg.LinAlgError:
            sv = np.array([1.0, 0.0])
        cond = sv[0] / sv[-1] if sv[-1] > 0 else math.inf
        if not cond <= MAX_CONDITION:
            raise UserError(f"{path}: field '{key}' is (nearly) singular: condition number {cond:.3g} "
                            f"(limit {MAX_CONDITION:g}); re-run ecompass calibrate")
        if not (MATRIX_GAIN[0] <= sv[-1] and sv[0] <= MATRIX_GAIN[1]):
            raise UserError(f"{path}: field '{key}' scales the field by {sv[-1]:.3g}..{sv[0]:.3g} "
                            f"(limits {MATRIX_GAIN[0]:g}..{MATRIX_GAIN[1]:g}); the file is damaged; "
                            "re-run ecompass calibrate")
        if np.linalg.det(arr) < 0:
            raise UserError(f"{path}: field '{key}' has a negative determinant: it mirrors the field and "
                            "would give headings of 360 - h; re-run ecompass calibrate (and check the axis "
                            "maps with ecompass inspect)")
        turn = rotation_deg(arr)
        if turn > MAX_ROTATION_DEG:
            raise UserError(f"{path}: field '{key}' turns the field by {turn:.1f} deg (the rotation in it; "
                            f"soft iron stretches without turning, and a mounting turns by {MAX_ROTATION_DEG:.0f} "
                            "deg at most): every heading would turn with it; the matrix is edited or from another "
                            "convention (transposed, or an axis map folded in); re-run ecompass calibrate, with "
                            "--mag-axes for the axes")
        return arr
    return v


def _check_shape(obj, path: str) -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH` (iteratively: no recursion to overflow)."""
    stack = [(obj, 0)]
    while stack:
        x, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise UserError(f"{path}: nested more than {MAX_DEPTH} levels deep; this is not a calibration "
                            "file from ecompass calibrate")
        if isinstance(x, dict):
            stack.extend((v, depth + 1) for v in x.values())
        elif isinstance(x, list):
            stack.extend((v, depth + 1) for v in x)


def _optional_number(d, key, path, default, integer=False):
    v = d.get(key)
    if v is None:
        return default
    ok = _is_number(v) and math.isfinite(v) and v >= 0 and (not integer or float(v).is_integer())
    if not ok:
        kind = "a non-negative integer" if integer else "a finite, non-negative number (or null)"
        raise UserError(f"{path}: field '{key}' = {json.dumps(v)[:40]} must be {kind}; "
                        "re-create the file with ecompass calibrate")
    return int(v) if integer else float(v)


#: The units a calibration file states for its numbers (``units``): the ones they are read in.
STATED_UNITS = {"offset": "gauss", "field_strength": "gauss", "matrix": "dimensionless"}


def _stated_units(units, path: str) -> None:
    """Refuse a ``units`` field that states other units than the numbers are read in (an edited file, or
    one written by another tool in uT): the offset would be read as Gauss all the same."""
    if units is None:
        return
    if not isinstance(units, dict):
        raise UserError(f"{path}: field 'units' must be an object such as {json.dumps(STATED_UNITS)}")
    for key, want in STATED_UNITS.items():
        got = units.get(key, want)
        if not isinstance(got, str) or got.strip().lower() != want:
            raise UserError(f"{path}: units.{key} = {json.dumps(got)[:40]}, but a calibration file holds "
                            f"{key.replace('_', ' ')} in {want} and it is read so; convert the numbers "
                            "(1 uT = 0.01 G) and state gauss, or re-create the file with ecompass calibrate")


def from_dict(d: dict, path: str = "<calibration>") -> Calibration:
    """Validate a parsed calibration file and build a :class:`Calibration`."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise UserError(f"{path}: not an ecompass calibration file (field 'format' must be '{FORMAT}')")
    ver = d.get("version")
    if not isinstance(ver, int) or ver > VERSION or ver < 1:
        raise UserError(f"{path}: calibration file version {ver!r} is not supported by this ecompass "
                        f"(supports 1..{VERSION}); upgrade ecompass or re-create the file")
    _stated_units(d.get("units"), path)
    offset = _need(d, "offset", path, "vec3")
    matrix = _need(d, "matrix", path, "mat3")
    model = _need(d, "model", path, None)
    if not isinstance(model, str):
        raise UserError(f"{path}: field 'model' must be a string such as \"full\"")
    conv_d = d.get("conventions", {})
    if not isinstance(conv_d, dict):
        raise UserError(f"{path}: field 'conventions' must be an object")
    conv = Conventions()
    checks = {"accel_convention": AccelConvention, "mag_units": MagUnits, "accel_units": AccelUnits,
              "frame": Frame}
    for k, v in conv_d.items():
        if not hasattr(conv, k) or k == "detected":
            # json.dumps: a key with a newline or a control character stays on one short line
            raise UserError(f"{path}: unknown convention {json.dumps(k)[:40]} in field 'conventions'")
        if k in checks:
            try:
                checks[k](v)
            except ValueError:
                allowed = "|".join(e.value for e in checks[k])
                raise UserError(f"{path}: conventions.{k} = {json.dumps(v)[:40]}; use one of {allowed}") from None
        if k in ("accel_scale", "mag_scale"):
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise UserError(f"{path}: conventions.{k} must be a positive number of counts per unit")
            try:
                v = parse_scale(v, f"{path}: conventions.{k}")
            except UserError:
                raise UserError(f"{path}: conventions.{k} must be a positive number of counts per unit") from None
        elif k == "forward":
            from .conventions import FORWARD_MAPS

            if v not in FORWARD_MAPS:
                raise UserError(f"{path}: conventions.forward = {json.dumps(v)[:40]}; use one of "
                                f"{'|'.join(FORWARD_MAPS)}")
        elif k in ("accel_axes", "mag_axes"):
            try:
                parse_axes(v)
            except UserError:
                raise UserError(f"{path}: conventions.{k} = {json.dumps(v)[:40]} is not an axis map "
                                "like x,y,z") from None
        elif not isinstance(v, str):
            raise UserError(f"{path}: conventions.{k} = {json.dumps(v)[:40]} must be a string")
        setattr(conv, k, v)
    fs = _optional_number(d, "field_strength", path, float("nan"))
    rp = _optional_number(d, "residual_pct", path, float("nan"))
    n = _optional_number(d, "samples", path, 0, integer=True)
    for key in ("quality", "details"):
        if d.get(key) is not None and not isinstance(d[key], dict):
            raise UserError(f"{path}: field '{key}' must be an object")
    return Calibration(offset=offset, matrix=matrix, model=str(model), conventions=conv,
                       field_strength=fs, residual_pct=rp, samples=n,
                       quality=d.get("quality") or {}, extra=d.get("details") or {},
                       created=str(d.get("created", "")), tool=str(d.get("tool", "")),
                       segments=_segments(d.get("segments"), path))


def _segments(seg, path):
    """Validate the optional ``segments`` field (per-segment calibrations and their time spans)."""
    if seg is None:
        return None
    where = f"{path}: field 'segments'"
    if not isinstance(seg, dict) or not isinstance(seg.get("spans"), list):
        raise UserError(f"{where} must be an object with a 'spans' list; re-create the file with ecompass calibrate")
    for key in ("source_rows", "source_duration_s"):
        if not isinstance(seg.get(key), (int, float)) or isinstance(seg.get(key), bool):
            raise UserError(f"{where}: '{key}' must be a number")
    for i, sp in enumerate(seg["spans"]):
        at = f"{where}: span {i + 1}"
        if not isinstance(sp, dict):
            raise UserError(f"{at} must be an object")
        try:
            t0, t1 = float(sp["t_start"]), float(sp["t_end"])
        except (KeyError, TypeError, ValueError):
            raise UserError(f"{at}: 't_start' and 't_end' must be numbers of seconds") from None
        if not (math.isfinite(t0) and math.isfinite(t1) and t0 <= t1):
            raise UserError(f"{at}: 't_start' {t0} must not be after 't_end' {t1}")
        if sp.get("calibrated"):
            sp["offset"] = _need(sp, "offset", at, "vec3").tolist()
            sp["matrix"] = _need(sp, "matrix", at, "mat3").tolist()
    return seg


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


def _bounded_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"an integer of {len(text.lstrip('-'))} digits")
    return int(text)


def loads(text: str, path: str = "<calibration>") -> Calibration:
    """Parse and validate calibration JSON text; any problem is a one-line :class:`UserError`.

    Parameters
    ----------
    text : str
        The file's content.
    path : str
        Name used in messages.
    """
    try:
        d = json.loads(text, parse_constant=_refuse_constant, parse_int=_bounded_int)
    except json.JSONDecodeError as e:
        head = text[:400]
        if "ecompass calibration exported for" in head or "CAL_MAG" in head:
            # An export is another tool's form of the numbers (its units, axes and equation): not read back.
            raise UserError(f"{path}: a calibration written by ecompass export for another tool, not the "
                            "calibration JSON; give the .json file it was exported from (ecompass calibrate "
                            "-o FILE.json)") from None
        raise UserError(f"{path}: line {e.lineno}: not valid JSON ({e.msg}); "
                        "re-create it with ecompass calibrate") from None
    except ValueError as e:
        raise UserError(f"{path}: not a calibration ({e}); re-create it with ecompass calibrate") from None
    except RecursionError:
        raise UserError(f"{path}: nested too deeply to be a calibration file; "
                        "re-create it with ecompass calibrate") from None
    _check_shape(d, path)
    return from_dict(d, path)


def load(path: str) -> Calibration:
    """Read and validate a calibration file; any problem is a one-line :class:`UserError`."""
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read(MAX_BYTES + 1)
    except FileNotFoundError:
        raise UserError(f"{path}: calibration file not found") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder; give the calibration file (CAL.json)") from None
    except (OSError, UnicodeDecodeError) as e:
        raise UserError(f"{path}: cannot read calibration file ({e.__class__.__name__}: "
                        f"{str(e)[:80]})") from None
    if len(text) > MAX_BYTES:
        raise UserError(f"{path}: larger than {MAX_BYTES // (1024 * 1024)} MB; this is not a calibration file "
                        "from ecompass calibrate")
    return loads(text, path)
