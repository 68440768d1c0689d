"""The conventions doctor: what a file holds and which conventions it follows.

:func:`inspect_file` reads a file and decides, from the data:

* the magnetometer units, from the field magnitude (the Earth's field is
  0.25-0.65 G = 25-65 uT = 25 000-65 000 nT);
* the mapping of magnetometer axes onto accelerometer axes, among the 48
  signed axis permutations: only the right one keeps the angle between
  gravity and the field constant while the sensor turns (:func:`axis_search`);
* the accelerometer sign, from the dip angle (the field points below the
  horizon in the northern hemisphere);
* with a gyro, the handedness: turning clockwise seen from above must
  increase the heading (:func:`handedness`);
* the orientation coverage, and a suggested ``ecompass calibrate`` command.

Two ambiguities no data can resolve are stated, not hidden: a mapping ``P``
with one accelerometer sign gives the same gravity-field angle as ``-P``
with the other sign (ecompass takes the mapping that is a rotation, as
between two right-handed chips, unless the format fixes the sign); and
with the sensor kept level, the horizontal axes cannot be told apart.
"""
from __future__ import annotations

import os
import shlex
from dataclasses import asdict, dataclass, field

import numpy as np

from . import io
from .conventions import (STANDARD_GRAVITY, TO_GAUSS, AccelConvention, AccelUnits, MagUnits,
                          detect_accel_convention, detect_accel_units, detect_mag_units, dip_angle_deg,
                          format_axes, forward_map, parse_axes, parse_scale, signed_permutations)
from .physical import TYPICAL_FIELD_G, accel_range_reason, field_range_reason, units_that_fit
from .coverage import azimuth_coverage_deg, coverage_pct, region_index
from .errors import UserError
from .median import median, percentile
from .heading import heading_deg, horizontal_field, roll_pitch_deg
from .recording import Recording
from .mag_faults import stuck_rows
from .rows import row_norm

#: Largest number of samples the axis search uses (evenly thinned).
SEARCH_SAMPLES = 20000
#: A mapping whose spread is within this factor of the best is not ruled out.
AMBIGUOUS_RATIO = 1.5
#: Below this tilt spread (degrees) the data are "near level".
LEVEL_TILT_DEG = 15.0
#: Window of the handedness check, seconds, and the least gyro turn in it that counts, degrees.
WINDOW_S = 0.2
MIN_TURN_DEG = 2.0
#: Least share of the rotation in a window about the vertical, and the largest |sin(pitch)|.
MIN_YAW_SHARE = 0.25
MAX_SIN_PITCH = 0.5
#: Ridge weight for the hard iron in the axis search (about (2 deg)^2 of gravity motion).
RIDGE = np.sin(np.radians(2.0)) ** 2
#: Tilt spread (degrees) from which a sphere fit determines the hard iron.
SPHERE_TILT_DEG = 45.0
#: A hard-iron estimate is kept only if it cuts the magnitude spread to this fraction or less.
IMPROVE = 0.8
#: The Earth's field, Gauss.
EARTH_FIELD_G = (0.25, 0.65)


@dataclass
class AxisCandidate:
    """One signed permutation and how constant it keeps the gravity-field angle."""

    axes: str
    spread_deg: float
    proper: bool


@dataclass
class Inspection:
    """Everything ``ecompass inspect`` reports; :meth:`to_dict` is the ``--json`` object."""

    path: str
    format: str
    format_detail: str
    topics: dict
    rows: int
    has_time: bool
    duration_s: float | None
    rates_hz: dict
    dropped: dict
    mag_units: str
    mag_units_reason: str
    field_strength_gauss: float
    accel_units: str
    accel_units_reason: str
    accel_convention: str
    accel_convention_reason: str
    dip_deg: float
    mag_axes: str
    mag_axes_reason: str
    mag_axes_ranking: list
    mag_axes_ambiguous: bool
    angle_spread_deg: float
    handedness: dict
    frame: str
    frame_reason: str
    tilt: dict
    coverage_pct: float
    azimuth_coverage_deg: float
    hard_iron_gauss: list | None
    suggested_command: str
    options: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    #: Accelerometer axis map the findings hold in (a handedness fix changes it).
    accel_axes: str = "x,y,z"
    #: What the azimuth coverage counted (``"6557 quasi-static samples"``).
    azimuth_counted: str = ""
    #: The board axis whose heading is wanted (``--forward``); the frame and tilt are those of body axes
    #: with it turned to x, the axis maps stay in the board's axes (calibrate composes it in).
    forward: str = "x"

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("options")
        return _jsonable(d)

    def lines(self) -> list[str]:
        """The human-readable report."""
        out = [f"file: {self.path}",
               f"format: {self.format}" + (f" ({self.format_detail})" if self.format_detail else "")]
        if self.topics:
            out.append("using: " + ", ".join(f"{k} from {v}" for k, v in self.topics.items()))
        if self.has_time and self.duration_s is not None:
            label = {"accel": "accelerometer", "mag": "magnetometer", "mag_kept": "magnetometer kept"}
            rates = ", ".join(f"{label.get(k, k)} {v:.1f} Hz" for k, v in self.rates_hz.items() if v)
            out.append(f"rows: {self.rows} over {self.duration_s:.1f} s" + (f"; rates: {rates}" if rates else ""))
        else:
            out.append(f"rows: {self.rows} (no time stamps in the file)")
        dropped = {k: v for k, v in (self.dropped or {}).items() if v}
        if dropped:
            out.append("dropped: " + ", ".join(f"{v} {k}" for k, v in dropped.items()))
        out.append(f"magnetometer units: {self.mag_units} ({self.mag_units_reason}); "
                   f"field {self.field_strength_gauss:.3f} G")
        out.append(f"accelerometer units: {self.accel_units} ({self.accel_units_reason})")
        out.append(f"accelerometer sign: {self.accel_convention} ({self.accel_convention_reason})")
        out.append(f"magnetometer axes onto accelerometer axes: {self.mag_axes} ({self.mag_axes_reason})")
        if self.mag_axes_ranking:
            out.append("  gravity-field angle spread per mapping: " + ", ".join(
                f"{c['axes']} {c['spread_deg']:.2f} deg" for c in self.mag_axes_ranking[:4]))
        h = self.handedness
        out.append("handedness (gyro): " + h.get("reason", "not checked"))
        if self.forward != "x":
            out.append(f"forward: the board's {self.forward} axis (--forward {self.forward}): frame, roll and pitch "
                       f"below are those of body axes with it turned to x; the axis maps above stay in the "
                       f"board's axes, and calibrate turns both")
        out.append(f"frame: {self.frame} ({self.frame_reason})")
        t = self.tilt
        out.append(f"tilt: roll {_range_text(t['roll_deg'])}, pitch {_range_text(t['pitch_deg'])} (1st-99th "
                   f"percentile of all {self.rows} rows); gravity direction varies by up to "
                   f"{t['spread_deg']:.0f} deg")
        out.append(f"coverage: {self.coverage_pct:.0f} % of the 100 equal-area regions of field directions; "
                   f"azimuth of the horizontal field {self.azimuth_coverage_deg:.0f} of 360 deg "
                   f"({self.azimuth_counted}, raw or with the hard iron removed where found; as calibrate counts it)")
        for n in self.notes:
            out.append("note: " + n)
        out.append("suggested: " + self.suggested_command)
        return out


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return None if not np.isfinite(f) else round(f, 6)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


# ---------------------------------------------------------------- pieces


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=1, keepdims=True)


def _thin(n: int, most: int) -> np.ndarray:
    return np.arange(n) if n <= most else np.linspace(0, n - 1, most).astype(int)


def axis_search(down: np.ndarray, mag: np.ndarray) -> list[tuple[np.ndarray, float, np.ndarray]]:
    """Rank the 48 signed permutations by the constancy of the gravity-field angle.

    For a mapping ``P`` (body = P @ file), ``d . (P m)`` must be constant up
    to the hard iron: ``d . P (m - b) = const``, that is ``d . P m = k + d . c``
    with ``c = P b``; ``k`` and ``c`` are fitted by (lightly ridged) linear
    least squares and the residual, divided by the field strength, is the
    angle spread.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Accelerometer (either sign), g, ideally quasi-static samples.
    mag : numpy.ndarray, shape (N, 3)
        Magnetometer, Gauss, file axes.

    Returns
    -------
    list of (P, spread_deg, c)
        Sorted by spread (radians of angle expressed in degrees); ``c`` is the
        hard iron in body axes, Gauss. ``P`` and ``-P`` always tie.
    """
    d = _unit(np.asarray(down, float))
    m = np.asarray(mag, float)
    # Each gravity direction (equal-area region) counts the same, so long rests in
    # one attitude do not outweigh the motion that tells mappings apart.
    reg = region_index(d)
    counts = np.bincount(reg[reg >= 0], minlength=100)
    w = np.where(reg >= 0, 1.0 / np.maximum(counts[np.clip(reg, 0, None)], 1), 0.0)
    w = w / w.sum()
    # Centred ridge regression: directions in which gravity hardly moves (level
    # data) cannot determine the hard iron, so those components shrink to zero
    # instead of trading off against the constant.
    dc = d - w @ d
    gram = (dc * w[:, None]).T @ dc + RIDGE * np.eye(3)
    out, done = [], {}
    for p in signed_permutations():
        # -P negates y, yc, c and r exactly (sums of negated terms, a solve with a negated right side)
        # and keeps |P m - c|: its spread is P's to the bit, so each pair is computed once.
        twin = done.get((0.0 - p).tobytes())          # 0 - p: +0.0 where p is 0, as in the twin
        if twin is not None:
            out.append((p, twin[1], -twin[2]))
            continue
        y = np.einsum("ij,ij->i", d, m @ p.T)
        yc = y - w @ y
        c = np.linalg.solve(gram, (dc * w[:, None]).T @ yc)
        r = yc - dc @ c
        strength = median(row_norm(m @ p.T - c), overwrite=True)      # row_norm: np.linalg.norm's bits
        spread = float(np.degrees(np.sqrt(w @ (r ** 2)) / max(strength, 1e-12)))
        out.append((p, spread, c))
        done[p.tobytes()] = out[-1]
    out.sort(key=lambda x: x[1])
    return out


def _circle_centre(x: np.ndarray, y: np.ndarray):
    """Centre of the least-squares circle through (x, y) if the data determine it, else None."""
    if len(x) < 10:
        return None
    a = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    coef, *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    cx, cy = coef[0], coef[1]
    r2 = coef[2] + cx * cx + cy * cy
    if r2 <= 0:
        return None
    r = np.sqrt(r2)
    # Trust the centre only if the arc around it is long enough and the fit is tight.
    arc = azimuth_coverage_deg(x - cx, y - cy)
    resid = np.sqrt(np.mean((np.hypot(x - cx, y - cy) - r) ** 2))
    if arc < 90.0 or resid > 0.35 * r or not (0.02 <= r <= 3.0):
        return None
    return np.array([cx, cy])


def _level_axes(down: np.ndarray):
    """Body +x projected on the horizontal, and 90 deg clockwise from it, in body axes (unit rows)."""
    d = _unit(np.asarray(down, float))
    fx = _unit(np.array([1.0, 0.0, 0.0]) - d[:, :1] * d)
    return fx, np.cross(d, fx)


def _sphere_centre(m: np.ndarray):
    a = np.column_stack([2 * m, np.ones(len(m))])
    coef, *_ = np.linalg.lstsq(a, np.einsum("ij,ij->i", m, m), rcond=None)
    return coef[:3]


def handedness(t: np.ndarray, down: np.ndarray, mag: np.ndarray, gyro: np.ndarray) -> dict:
    """Check that turning clockwise seen from above increases the heading.

    The rotation rate about the down axis, ``w . d``, is the rate of
    heading change; its sign must match the sign of the heading's change.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Time, seconds (or sample numbers: only signs are compared).
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes.
    mag : numpy.ndarray, shape (N, 3)
        Field, body axes, hard iron removed where known.
    gyro : numpy.ndarray, shape (N, 3)
        Body rates in the accelerometer's axes, rad/s.

    Returns
    -------
    dict
        ``checked``, ``ok``, ``agreement`` (fraction of turning samples
        whose signs agree), ``samples`` and ``reason``.
    """
    h = np.radians(heading_deg(down, mag))
    du = _unit(np.asarray(down, float))
    # Heading of body +x is well defined only while +x stays near the horizontal.
    ok = np.isfinite(h) & np.all(np.isfinite(gyro), axis=1) & np.isfinite(t) & (np.abs(du[:, 0]) < MAX_SIN_PITCH)
    idx = np.nonzero(ok)[0]
    if idx.size < 20:
        return {"checked": False, "ok": None, "agreement": None, "samples": 0,
                "reason": "not checked (too few samples with a gyro and body x near the horizontal)"}
    yaw = np.einsum("ij,ij->i", np.asarray(gyro, float), du)          # rad/s about down
    dt = np.diff(t)
    dt_med = median(dt[dt > 0], overwrite=True) if np.any(dt > 0) else 1.0
    # Compare over windows of about 0.2 s (20 samples without time): per-sample
    # heading steps are mostly noise.
    step = max(1, int(round(WINDOW_S / dt_med))) if dt_med < 1.0 else 20
    dh_all = np.angle(np.exp(1j * np.diff(h)))                       # wrapped per-step change
    turn_all = 0.5 * (yaw[1:] + yaw[:-1]) * dt
    wn = np.linalg.norm(np.asarray(gyro, float), axis=1)
    total_all = 0.5 * (wn[1:] + wn[:-1]) * dt
    good_step = ok[1:] & ok[:-1] & (dt > 0) & (dt < 5 * dt_med)
    dh_all = np.where(good_step, dh_all, np.nan)
    turn_all = np.where(good_step, turn_all, np.nan)
    nwin = dh_all.size // step
    if nwin < 5:
        return {"checked": False, "ok": None, "agreement": None, "samples": 0,
                "reason": "not checked (recording too short)"}
    dh = dh_all[:nwin * step].reshape(nwin, step).sum(axis=1)      # NaN if any step is bad
    turn = turn_all[:nwin * step].reshape(nwin, step).sum(axis=1)
    total = total_all[:nwin * step].reshape(nwin, step).sum(axis=1)
    # Only windows turning mostly about the vertical: there the heading rate is the
    # vertical rotation rate; rolling and pitching of a tilted body also move it.
    use = np.isfinite(dh) & np.isfinite(turn) & (np.abs(turn) > np.radians(MIN_TURN_DEG))
    # The heading rate is w.d + (roll rate) sin(pitch): the vertical turn must dominate
    # what rolling a pitched body could add.
    sp = np.where(ok, np.abs(np.nan_to_num(du[:, 0], nan=1.0)), 1.0)[1:]
    sp = sp[:nwin * step].reshape(nwin, step).max(axis=1)
    use &= np.abs(turn) > np.maximum(MIN_YAW_SHARE, 2.0 * sp) * total
    n = int(use.sum())
    if n < 5:
        return {"checked": False, "ok": None, "agreement": None, "samples": n,
                "reason": f"not checked (only {n} windows turning by more than {MIN_TURN_DEG:.0f} deg)"}
    agree = float(np.mean(np.sign(dh[use]) == np.sign(turn[use])))
    good = agree > 0.5
    why = (f"{'ok' if good else 'MIRRORED'}: the heading turns the way the gyro does in {100 * agree:.0f} % of "
           f"{n} turning windows")
    if not good:
        why += ("; turning clockwise seen from above decreases the heading, so the axes form a left-handed "
                "frame (or the gyro axes differ from the accelerometer's)")
    return {"checked": True, "ok": good, "agreement": agree, "samples": n, "reason": why}


def _units(given: str | None, fmt_units: str | None, fmt: str, enum, detect, data, how: str):
    """Units in the order given -> the format's -> detected, with the reason."""
    if given and given != "auto":
        return enum(given).value, "given"
    if fmt_units and given != "auto":
        return fmt_units, f"the {fmt} format's"
    det = detect(data)
    return det.value, how + det.reason


def _as_g(rec: Recording, accel_units: str | None):
    units, why = _units(accel_units, rec.conventions.get("accel_units"), rec.format, AccelUnits,
                        detect_accel_units, rec.accel, "detected: ")
    a = rec.accel / STANDARD_GRAVITY if units == AccelUnits.MPS2.value else rec.accel
    return a, units, why


def _as_gauss(rec: Recording, mag_units: str | None):
    units, why = _units(mag_units, rec.conventions.get("mag_units"), rec.format, MagUnits,
                        detect_mag_units, rec.mag, "detected from the field magnitude: ")
    return rec.mag * TO_GAUSS[MagUnits(units)], units, why


# ---------------------------------------------------------------- main


def inspect_recording(rec: Recording, accel_convention: str | None = None, mag_units: str | None = None,
                      accel_units: str | None = None, mag_axes: str | None = None,
                      accel_axes: str | None = None, frame: str | None = None,
                      inclination_deg: float | None = None, reader_options: dict | None = None,
                      mag_scale: float | None = None, accel_scale: float | None = None,
                      forward: str | None = None, **_ignored) -> Inspection:
    """Decide a recording's conventions from its data.

    Parameters
    ----------
    rec : Recording
        Raw samples in the file's axes and units.
    accel_convention : {"gravity", "specific-force"}, optional
        Known accelerometer sign (default: the format's, else detected).
    mag_units, accel_units : str, optional
        Known units (default: the format's, else detected).
    mag_axes : str, optional
        Mapping to check instead of the format's (for example ``"y,x,-z"``).
    accel_axes : str, optional
        Remap the accelerometer (and gyro) columns first.
    frame : {"z-down", "z-up"}, optional
        Body frame for roll and pitch (default: the format's, else detected).
    inclination_deg : float, optional
        Expected inclination, degrees (down positive), for the southern hemisphere.
    reader_options : dict, optional
        ``instance``, ``imu_topic``, ``mag_topic`` that were used, for the
        suggested command.
    mag_scale, accel_scale : float, optional
        Counts per unit of raw integer readings (suggested when the magnitudes fit no unit).
    forward : {"x", "-x", "y", "-y", "z", "-z"}, optional
        The board axis that points forward (``--forward``): the frame and tilt are reported for it,
        and it is carried into the suggested command.
    """
    from .physical import dead_axis_reason

    dead = dead_axis_reason(rec.accel, rec.mag, rec.info.get("columns"))
    if dead:
        # Every conclusion below (axes, sign, coverage) would be drawn from two axes.
        raise UserError(f"{rec.source}: {dead}" if rec.source else dead)
    notes = []
    fkey = "x" if forward in (None, "auto") else str(forward).strip().lower().removeprefix("+")
    fmap = forward_map(fkey)
    scales = {}
    if mag_scale is not None or accel_scale is not None:
        sa = parse_scale(accel_scale, "--accel-scale") if accel_scale is not None else 1.0
        sm = parse_scale(mag_scale, "--mag-scale") if mag_scale is not None else 1.0
        scales = {k: v for k, v in (("--accel-scale", accel_scale), ("--mag-scale", mag_scale)) if v is not None}
        rec = Recording(rec.t, rec.accel / sa, rec.mag / sm, rec.gyro, rec.source, rec.format,
                        dict(rec.conventions), dict(rec.info), rec.has_time)
    for name, val in (("accel_convention", accel_convention), ("frame", frame)):
        allowed = {"accel_convention": ("gravity", "specific-force", "auto"), "frame": ("z-down", "z-up", "auto")}
        if val is not None and val not in allowed[name]:
            raise UserError(f"--{name.replace('_', '-')} {val!r}: use one of {'|'.join(allowed[name])}")
    if accel_axes not in (None, "auto") and accel_axes != (rec.conventions.get("accel_axes") or "x,y,z"):
        pa = parse_axes(accel_axes, "--accel-axes")
        rec = Recording(rec.t, rec.accel @ pa.T, rec.mag, None if rec.gyro is None else rec.gyro @ pa.T,
                        rec.source, rec.format, dict(rec.conventions), dict(rec.info), rec.has_time)
    else:
        accel_axes = None
    acc, a_units, a_why = _as_g(rec, accel_units)
    mag, m_units, m_why = _as_gauss(rec, mag_units)
    gyro = rec.gyro
    ok = np.all(np.isfinite(acc), axis=1) & np.all(np.isfinite(mag), axis=1)
    ok &= (np.linalg.norm(acc, axis=1) > 0) & (np.linalg.norm(mag, axis=1) > 0)
    if gyro is not None:
        ok &= np.all(np.isfinite(gyro), axis=1)
    # Rows where the magnetometer is stuck are not the field: the axis search, the sign and the coverage
    # would be drawn from one reading seen under many tilts (heading treats them alike, mag_faults).
    stuck, said = stuck_rows(acc, mag)
    if said:
        ok &= ~stuck
        notes += [f"{w}; the inspection leaves them out" for w in said]
    if ok.sum() < 10:
        raise UserError(f"{rec.source}: fewer than 10 rows with finite accelerometer and magnetometer values")
    t = rec.t[ok]
    acc, mag = acc[ok], mag[ok]
    gyro = None if gyro is None else gyro[ok]

    # Quasi-static samples measure gravity alone; they make the angle test sharp. No gyro gate: the
    # mappings are ranked on the same samples, so motion's error is common to all of them, while the
    # ranking needs the tilted orientations that a hand-turned log visits only while turning.
    an = np.linalg.norm(acc, axis=1)
    qs = np.abs(an - 1.0) < 0.05
    if qs.sum() < 50:
        qs = np.ones(len(acc), dtype=bool)
        notes.append("few quasi-static samples (|a| within 5 % of 1 g); the axis search uses all samples")
    sel = np.nonzero(qs)[0][_thin(int(qs.sum()), SEARCH_SAMPLES)]
    ranking = axis_search(acc[sel], mag[sel])

    # Tilt spread: how far the gravity direction moves (samples within 10 % of 1 g).
    du = _unit(acc[np.abs(an - 1.0) < 0.10] if np.count_nonzero(np.abs(an - 1.0) < 0.10) >= 10 else acc)
    mean_d = du.mean(axis=0)
    mean_d /= np.linalg.norm(mean_d)
    spread = float(percentile(np.degrees(np.arccos(np.clip(du @ mean_d, -1, 1))), 99))
    level = spread < LEVEL_TILT_DEG

    # Pairs {P, -P} tie; rank the 24 pairs by their best member. A pair is known by the bytes of its two
    # signed permutations (0 written as +0.0): equal bytes are equal matrices, as np.array_equal has them.
    pairs, seen = [], set()
    for p, s, c in ranking:
        key = frozenset(((0.0 + p).tobytes(), (0.0 - p).tobytes()))
        if key not in seen:
            seen.add(key)
            pairs.append((p, s, c))
    best_s = pairs[0][1]
    tied = [pp for pp in pairs if pp[1] <= AMBIGUOUS_RATIO * best_s + 1e-9]
    runner = pairs[1][1] if len(pairs) > 1 else float("nan")

    def in_tied(spec):
        q = parse_axes(spec)
        return any(np.array_equal(q, p) or np.array_equal(q, -p) for p, _, _ in tied)

    fmt_axes = rec.conventions.get("mag_axes")
    given_axes = mag_axes
    fixed_sign = accel_convention if accel_convention != "auto" else None
    fixed_sign = fixed_sign or (None if accel_convention == "auto" else rec.conventions.get("accel_convention"))
    if given_axes:
        chosen = parse_axes(given_axes, "--mag-axes")
        how = "given"
        exact = True
    elif fmt_axes and in_tied(fmt_axes):
        chosen = parse_axes(fmt_axes)
        how = f"the {rec.format} format's; the data agree"
        exact = True
    elif in_tied("x,y,z"):
        chosen = np.eye(3)
        how = "the file's own axes; the data agree"
        exact = False
    else:
        chosen = pairs[0][0]
        how = "found from the data"
        exact = False
        if fmt_axes:
            notes.append(f"the {rec.format} format puts the magnetometer in the accelerometer's axes ({fmt_axes}), "
                         f"but the data fit {format_axes(chosen)} better")
    ambiguous = len(tied) > 1
    sign_fix = None
    if given_axes and np.linalg.det(chosen) < 0:
        notes.append(f"--mag-axes {given_axes} is a reflection (determinant -1): a physical sensor's axes are "
                     f"right-handed, so it mirrors the heading unless one of the file's sensors is left-handed; "
                     f"the rotation {format_axes(-chosen)} with the other accelerometer sign fits as well")
    if not exact:
        # The pair is chosen; pick its sign. The dip angle fixes P against -P once the
        # accelerometer sign is known; without it, take the rotation (two right-handed chips).
        cand = [chosen, -chosen]
        if fixed_sign:
            sgn = 1.0 if fixed_sign == AccelConvention.GRAVITY.value else -1.0
            expect_down = True if inclination_deg is None else inclination_deg >= 0
            dips = [median(dip_angle_deg(sgn * acc, mag @ q.T - _hard_iron(ranking, q)), overwrite=True) for q in cand]
            chosen = cand[0] if (dips[0] > 0) == expect_down else cand[1]
            if np.linalg.det(chosen) < 0:
                # A reflection makes a wrong accelerometer sign look right (heading 180 - h): never suggest it.
                chosen = -chosen
                other = (AccelConvention.SPECIFIC_FORCE if fixed_sign == AccelConvention.GRAVITY.value
                         else AccelConvention.GRAVITY).value
                sign_fix = other
                notes.append(f"with the accelerometer sign {fixed_sign}, only the reflection {format_axes(-chosen)} "
                             f"(determinant -1) makes the field point {'down' if expect_down else 'up'}; "
                             "two right-handed chips never need a reflection, so ecompass keeps the rotation "
                             f"{format_axes(chosen)}: the accelerometer sign is {other} (--accel-convention {other})")
        else:
            chosen = cand[0] if np.linalg.det(cand[0]) > 0 else cand[1]
            notes.append(f"{format_axes(chosen)} with this accelerometer sign and {format_axes(-chosen)} with the "
                         "opposite sign fit equally well; ecompass takes the mapping that is a rotation "
                         "(two right-handed chips)")
    c_body = _hard_iron(ranking, chosen)
    m_axes = mag @ chosen.T
    spread_chosen = next(s for p, s, _ in ranking if np.array_equal(p, chosen))
    if given_axes:
        reason = how + f"; angle spread {spread_chosen:.2f} deg (best mapping {format_axes(pairs[0][0])}: {best_s:.2f} deg)"
    elif level:
        reason = (how + f"; the gravity direction varies by only {spread:.0f} deg, so only the vertical axis can be "
                  "told from the data" if ambiguous else how)
    elif ambiguous:
        reason = how + f"; {len(tied)} mappings fit about as well (spread {best_s:.2f} deg), the data cannot decide"
    else:
        reason = how + f"; gravity-field angle spread {spread_chosen:.2f} deg against {runner:.2f} deg for the next"

    # Hard iron, for the dip, the coverage and the handedness check (the fit proper is calibrate's).
    hard, hard_how, m_corr, hx, hy = _remove_hard_iron(acc, m_axes, c_body, spread)
    if hard is not None:
        notes.append(f"hard iron estimated for this inspection ({hard_how}): "
                     f"[{hard[0]:+.3f}, {hard[1]:+.3f}, {hard[2]:+.3f}] G")
    field_g = median(np.linalg.norm(m_corr, axis=1), overwrite=True)

    # Accelerometer sign.
    if accel_convention not in (None, "auto"):
        conv, conv_why = accel_convention, "given"
    elif rec.conventions.get("accel_convention") and accel_convention != "auto":
        conv = rec.conventions["accel_convention"]
        conv_why = f"the {rec.format} format's"
    else:
        det = detect_accel_convention(acc, m_corr, inclination_deg)
        conv, conv_why = det.value, "detected: " + det.reason
    down = acc if conv == AccelConvention.GRAVITY.value else -acc
    dip = median(dip_angle_deg(down, m_corr), overwrite=True)
    expect_down = True if inclination_deg is None else inclination_deg >= 0
    if (dip > 0) != expect_down:
        notes.append(f"with these conventions the field points {'up' if dip < 0 else 'down'} (dip {dip:+.1f} deg): "
                     "southern hemisphere, or the accelerometer sign or axes are wrong")
    if "detected" not in conv_why:
        conv_why += f"; dip angle {dip:+.1f} deg"
    m_cov = m_hand = m_corr
    cov = coverage_pct(m_cov)
    from .coverage import heading_coverage
    from .fit.static import orientation_mask

    # The heading coverage as calibrate counts it (one definition: coverage.heading_coverage).
    az, az_counted, _ = heading_coverage(down, [m_axes, m_corr], orientation_mask(down))
    field_why = field_range_reason(field_g, m_units)
    if field_why:
        notes.append(field_why)
        if not units_that_fit(field_g, m_units) and "--mag-scale" not in scales and field_g > 0:
            # Raw counts: gravity fixes the accelerometer's scale, but the field's needs the site's strength.
            raw = field_g / TO_GAUSS[MagUnits(m_units)]
            m_units, scales["--mag-scale"] = "gauss", f"{raw / TYPICAL_FIELD_G:.4g}"
            notes.append(f"raw magnetometer counts? --mag-units gauss --mag-scale {scales['--mag-scale']} assumes "
                         f"a field of {TYPICAL_FIELD_G} G; with the site's field F G (ecompass field --location), "
                         f"give --mag-scale {raw:.4g}/F")
    a_med = median(np.linalg.norm(acc, axis=1), overwrite=True)
    acc_range = accel_range_reason(a_med, a_units)
    if acc_range:
        notes.append(acc_range)
        raw = a_med * (STANDARD_GRAVITY if a_units == AccelUnits.MPS2.value else 1.0)
        if raw > 20 and "--accel-scale" not in scales:
            a_units, scales["--accel-scale"] = "g", f"{raw:.5g}"

    # Frame (only roll and pitch depend on it), in body axes: after --forward's turn, as calibrate has them.
    down_body = down if fkey == "x" else down @ fmap.T
    fmt_frame = rec.conventions.get("frame")
    if frame not in (None, "auto"):
        frame_why = "given"
    elif fmt_frame and frame != "auto":
        frame, frame_why = fmt_frame, f"the {rec.format} format's"
    else:
        zdown = median(down_body[:, 2]) >= 0
        frame = "z-down" if zdown else "z-up"
        frame_why = f"detected: body z points {'down' if zdown else 'up'} on average"
    roll, pitch = roll_pitch_deg(down_body, frame)
    tilt = {"roll_deg": _circular_range(roll), "pitch_deg": _circular_range(pitch),
            "spread_deg": spread}
    if level:
        notes.append(f"near-level data (gravity varies by {spread:.0f} deg): only a 2-D (level-turn) calibration "
                     "is possible; tilt the sensor through all orientations for a 3-D one")

    # Handedness with the gyro.
    hand = {"checked": False, "ok": None, "agreement": None, "samples": 0, "reason": "not checked (no gyro)"}
    accel_axes_fix = None
    if gyro is not None:
        hand = handedness(t, down, m_hand, gyro)
        if hand["checked"] and not hand["ok"]:
            # Flip body y in all sensors: the frame becomes right-handed.
            f = np.diag([1.0, -1.0, 1.0])
            accel_axes_fix = "x,-y,z"
            fixed = handedness(t, down @ f, m_hand @ f, gyro @ f)
            if fixed["checked"] and fixed["ok"]:
                reason += (f"; but the file's frame is left-handed (see the handedness): with y flipped in every "
                           f"sensor (--accel-axes {accel_axes_fix}) the mapping {format_axes(chosen)} becomes "
                           f"{format_axes(f @ chosen)}")
                chosen = f @ chosen
                hand["reason"] += (f"; flipping one axis fixes it: --accel-axes {accel_axes_fix} "
                                   f"--mag-axes {format_axes(chosen)}")
            else:
                accel_axes_fix = None

    # Suggested command: the decisions the file's format does not already make.
    flags = []
    ropts = {k: v for k, v in (reader_options or {}).items() if v is not None}
    for k in ("instance", "imu_topic", "mag_topic"):
        if k in ropts:
            flags += ["--" + k.replace("_", "-"), str(ropts[k])]
    if not rec.conventions.get("accel_units") or accel_units not in (None, "auto"):
        flags += ["--accel-units", a_units]
    if not rec.conventions.get("mag_units") or mag_units not in (None, "auto"):
        flags += ["--mag-units", m_units]
    for k, v in scales.items():
        flags += [k, str(v)]
    if not rec.conventions.get("accel_convention") or accel_convention not in (None, "auto") or sign_fix:
        flags += ["--accel-convention", sign_fix or conv]
    axes_str = format_axes(chosen)
    if accel_axes_fix or accel_axes:
        if accel_axes_fix and accel_axes:
            accel_axes_fix = format_axes(np.diag([1.0, -1.0, 1.0]) @ parse_axes(accel_axes))
        flags += ["--accel-axes", accel_axes_fix or accel_axes]
    if axes_str != (rec.conventions.get("mag_axes") or "x,y,z") or given_axes:
        flags += ["--mag-axes", axes_str]
    if fkey != "x":
        flags += ["--forward", fkey]
    stem = os.path.splitext(os.path.basename(rec.source.rstrip("/")))[0] or "calibration"
    cmd = " ".join(["ecompass", "calibrate", shlex.quote(rec.source)] + [shlex.quote(f) for f in flags]
                   + ["-o", shlex.quote(stem + ".cal.json")])

    info = rec.info or {}
    rates = dict(info.get("rates_hz") or {})
    if not rates and rec.has_time and len(rec.t) > 1:
        span = float(rec.t[-1] - rec.t[0])
        if span > 0:
            rates = {"accel": (len(rec.t) - 1) / span, "mag": (len(rec.t) - 1) / span}
    duration = info.get("duration_s")
    if duration is None and rec.has_time and len(rec.t) > 1:
        duration = float(rec.t[-1] - rec.t[0])
    # The reader's warnings (a log cut short, a time column read as ms) first, as the other commands print them.
    notes = list(info.get("warnings", [])) + list(info.get("notes", [])) + notes
    return Inspection(
        path=rec.source, format=rec.format, format_detail=info.get("format_detail", ""),
        topics=dict(info.get("topics", {})), rows=len(rec), has_time=rec.has_time, duration_s=duration,
        rates_hz={k: v for k, v in rates.items() if v is not None}, dropped=dict(info.get("dropped", {})),
        mag_units=m_units, mag_units_reason=m_why, field_strength_gauss=field_g,
        accel_units=a_units, accel_units_reason=a_why,
        accel_convention=conv, accel_convention_reason=conv_why, dip_deg=dip,
        mag_axes=axes_str, mag_axes_reason=reason,
        mag_axes_ranking=[{"axes": format_axes(p), "spread_deg": s, "proper": bool(np.linalg.det(p) > 0)}
                          for p, s, _ in pairs[:6]],
        mag_axes_ambiguous=ambiguous, angle_spread_deg=spread_chosen, handedness=hand,
        frame=frame, frame_reason=frame_why, tilt=tilt, coverage_pct=cov, azimuth_coverage_deg=az, azimuth_counted=az_counted,
        hard_iron_gauss=None if hard is None else [float(x) for x in hard],
        suggested_command=cmd, options=ropts, notes=notes,
        accel_axes=accel_axes_fix or accel_axes or rec.conventions.get("accel_axes") or "x,y,z", forward=fkey)


def _circular_range(deg: np.ndarray) -> list:
    """1st and 99th percentile of angles around their circular mean (so 179 and -179 are close), degrees.

    Both ends are wrapped into (-180, 180]; a range through +-180 deg has ``lo > hi``, and
    one spanning (nearly) the whole circle is ``[-180, 180]``.
    """
    a = np.radians(np.asarray(deg, float))
    a = a[np.isfinite(a)]
    if a.size == 0:
        return [float("nan"), float("nan")]
    mean = np.angle(np.mean(np.exp(1j * a)))
    dev = np.angle(np.exp(1j * (a - mean)))
    p1, p99 = np.degrees(percentile(dev, [1, 99]))
    if p99 - p1 >= 350.0:
        return [-180.0, 180.0]
    lo, hi = (float((v + 180.0) % 360.0 - 180.0) for v in np.degrees(mean) + np.array([p1, p99]))
    return [lo, hi]


def _range_text(r) -> str:
    """An angle range from :func:`_circular_range` in words: never past +-180 deg."""
    lo, hi = r
    if not (np.isfinite(lo) and np.isfinite(hi)):
        return "n/a"
    if lo <= -180.0 and hi >= 180.0:
        return "all angles"
    span = (hi - lo) % 360.0
    if span >= 300.0:
        return f"nearly all angles ({span:.0f} of 360 deg)"
    if lo > hi:
        return f"{lo:+.0f}..{hi:+.0f} deg through 180"
    return f"{lo:+.0f}..{hi:+.0f} deg"


def _relative_spread(v: np.ndarray) -> float:
    n = np.linalg.norm(v, axis=1)
    return float(np.std(n) / max(np.mean(n), 1e-12))


def _remove_hard_iron(acc: np.ndarray, m: np.ndarray, c_fit: np.ndarray, spread_deg: float):
    """A rough hard iron, kept only where it makes the field magnitude clearly more constant.

    With the gravity direction varying by ``SPHERE_TILT_DEG`` or more, the
    candidates are a sphere fit and the gravity-field fit of the axis search;
    below that, the centre of the horizontal circle that level turns trace.
    Already calibrated data (PX4, ArduPilot) keep no offset.

    Parameters
    ----------
    acc : numpy.ndarray, shape (N, 3)
        Accelerometer (either sign), g.
    m : numpy.ndarray, shape (N, 3)
        Field in body axes, Gauss.
    c_fit : numpy.ndarray, shape (3,)
        Hard iron from :func:`axis_search`, Gauss.
    spread_deg : float
        How far the gravity direction moves, degrees.

    Returns
    -------
    offset : numpy.ndarray or None
        Body-frame offset, Gauss (mean over the samples for the level case).
    how : str
    m_corr : numpy.ndarray, shape (N, 3)
        Field with the offset removed, body axes.
    hx, hy : numpy.ndarray
        Horizontal field components (heading-aligned level frame), offset removed.
    """
    if spread_deg >= SPHERE_TILT_DEG:
        cands = {"sphere fit": _sphere_centre(m), "gravity-field fit": np.asarray(c_fit, float)}
        name = min(cands, key=lambda k: _relative_spread(m - cands[k]))
        b = cands[name]
        if _relative_spread(m - b) > IMPROVE * _relative_spread(m):
            name, b = "none", None
        mc = m if b is None else m - b
        hf = horizontal_field(acc, mc)
        return b, name, mc, hf[:, 0], hf[:, 1]
    hf = horizontal_field(acc, m)
    hx, hy = hf[:, 0], hf[:, 1]
    cc = _circle_centre(hx, hy)
    if cc is not None:
        h0 = np.column_stack([hx, hy])
        h1 = h0 - cc
        if _relative_spread(h1) < IMPROVE * _relative_spread(h0):
            fx, fy = _level_axes(acc)
            shift = cc[0] * fx + cc[1] * fy
            return shift.mean(axis=0), "centre of the level-turn circle", m - shift, h1[:, 0], h1[:, 1]
    return None, "none", m, hx, hy


def _hard_iron(ranking, p) -> np.ndarray:
    return next(c for q, _, c in ranking if np.array_equal(q, p))


def inspect_file(path: str, instance: int | None = None, imu_topic: str | None = None,
                 mag_topic: str | None = None, **options) -> Inspection:
    """Read ``path`` and inspect it (see :func:`inspect_recording` for ``options``).

    Parameters
    ----------
    path : str
        Any file :func:`ecompass.io.read` accepts.
    instance, imu_topic, mag_topic : optional
        Reader options.
    """
    ropts = {k: v for k, v in (("instance", instance), ("imu_topic", imu_topic), ("mag_topic", mag_topic))
             if v is not None}
    # Reader options that change what is read (not only which topic).
    ropts.update({k: options.pop(k) for k in ("raw_mag", "rate", "variables") if options.get(k) is not None})
    rec = io.read(path, **ropts)
    return inspect_recording(rec, reader_options=ropts, **options)
