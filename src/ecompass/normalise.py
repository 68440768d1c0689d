"""Normalise a recording: axes, units and sign, into body-frame down and field.

After this stage every array is in the body frame: ``down`` is the
gravity direction in g (whatever the accelerometer's sign convention) and
``mag`` is in Gauss. Nothing downstream needs to know the file's conventions.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .conventions import (STANDARD_GRAVITY, TO_GAUSS, AccelConvention, AccelUnits, Conventions, Frame,
                          MagUnits, detect_accel_convention, detect_accel_units, detect_mag_units,
                          format_axes, forward_map, parse_axes, parse_scale)
from .errors import UserError
from .median import median
# A magnitude this far from the Earth's in the units a header states is in other units (Gauss, g).
from .physical import RAW_FIELD_G as STATED_FIELD_G
from .physical import STATED_ACCEL_G, dead_axis_reason, hemisphere_warning, mixed_units_reason
from .mag_faults import stuck_rows
from .plausible import screen
from .recording import Recording
from .rows import RowSizes, row_finite


@dataclass
class Normalised:
    """Body-frame samples ready for fitting and heading.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    down : numpy.ndarray, shape (N, 3)
        Gravity direction (accelerometer with the sign made "down"), g.
    mag : numpy.ndarray, shape (N, 3)
        Raw (uncalibrated) field, Gauss, body axes.
    gyro : numpy.ndarray or None
        Body rates, rad/s, in the accelerometer's body axes.
    conventions : Conventions
        What was used, with ``detected`` filled for the detected ones.
    messages : list of str
        One line per detected convention: what, why, and how to override.
    warnings : list of str
        Conventions given that are physically doubtful (a reflecting axis map).
    """

    t: np.ndarray
    down: np.ndarray
    mag: np.ndarray
    gyro: np.ndarray | None
    conventions: Conventions
    messages: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    #: Row norms of ``down`` and ``mag`` (:class:`ecompass.rows.RowSizes`) the checks share; each belongs
    #: to its array only (``RowSizes.of`` checks), so a copy with another ``mag`` does not reuse it.
    down_sizes: object = None
    mag_sizes: object = None


def _choice(name, value, enum):
    try:
        return enum(value).value
    except ValueError:
        allowed = "|".join(e.value for e in enum)
        raise UserError(f"--{name.replace('_', '-')} {value!r}: use one of {allowed}") from None


def normalise(rec: Recording, *args, **kwargs) -> Normalised:
    """Resolve conventions and bring a recording into body axes, g and Gauss.

    See :func:`_normalise` for the parameters; errors name the file.
    """
    try:
        return _normalise(rec, *args, **kwargs)
    except UserError as e:
        msg = str(e)
        if rec.source and not msg.startswith(rec.source) and not msg.startswith("--"):
            raise UserError(f"{rec.source}: {msg}") from None
        raise



def _stated_units_agree(rec: Recording, key: str, stated: str, v: np.ndarray) -> None:
    """Refuse units a file's header states when the data's magnitude says another unit (the user's two
    statements disagree: the header and the numbers)."""
    n = np.linalg.norm(v, axis=1)
    n = n[np.isfinite(n) & (n > 0)]
    if n.size < 10:
        return
    med = float(median(n, overwrite=True))
    if key == "mag_units":
        value, (lo, hi), det = med * TO_GAUSS[MagUnits(stated)], STATED_FIELD_G, detect_mag_units(v)
        what, option = "magnetometer", "--mag-units"
    else:
        value = med / (STANDARD_GRAVITY if stated == AccelUnits.MPS2.value else 1.0)
        (lo, hi), det, what, option = STATED_ACCEL_G, detect_accel_units(v), "accelerometer", "--accel-units"
    if lo <= value <= hi or det.value == stated:
        return
    raise UserError(f"{rec.source}: {rec.conventions[key + '_from']} states the {what} in {stated}, but the data "
                    f"read as {det.value} ({det.reason}): the header and the numbers disagree; fix the header's "
                    f"unit, or give {option} {det.value} if the numbers are right")


def _normalise(rec: Recording, accel_convention: str | None = None, mag_units: str | None = None,
              accel_units: str | None = None, accel_axes: str | None = None,
              mag_axes: str | None = None, frame: str | None = None,
              inclination_deg: float | None = None, mag_scale: float | None = None,
              accel_scale: float | None = None, forward: str | None = None) -> Normalised:
    """Resolve conventions and bring a recording into body axes, g and Gauss.

    Each option is taken, in order, from the argument, from the format's own
    conventions (``rec.conventions``), and otherwise detected (``"auto"``
    forces detection).

    Parameters
    ----------
    rec : Recording
        Raw samples.
    accel_convention : {"gravity", "specific-force", "auto"}, optional
    mag_units : {"gauss", "ut", "nt", "mgauss", "tesla", "auto"}, optional
    accel_units : {"g", "m/s2", "auto"}, optional
    accel_axes, mag_axes : str, optional
        Axis maps, for example ``"y,x,-z"`` (see :func:`ecompass.conventions.parse_axes`).
    frame : {"z-down", "z-up", "auto"}, optional
        Only affects roll and pitch.
    inclination_deg : float, optional
        Expected inclination (degrees, down positive) to resolve the sign in
        the southern hemisphere.
    mag_scale, accel_scale : float, optional
        Counts per unit.
    forward : {"x", "-x", "y", "-y", "z", "-z"}, optional
        The board axis that points forward: composed into both axis maps
        (:func:`ecompass.conventions.forward_map`), so it becomes body x.
    """
    fmt = rec.conventions
    conv = Conventions()
    msgs = []
    dead = dead_axis_reason(rec.accel, rec.mag, rec.info.get("columns"))
    if dead:
        raise UserError(f"{rec.source}: {dead}" if rec.source else dead)

    def pick(name, given):
        if given is not None:
            return given
        return fmt.get(name, "auto")

    conv.accel_axes = pick("accel_axes", accel_axes)
    conv.mag_axes = pick("mag_axes", mag_axes)
    if conv.accel_axes == "auto":
        conv.accel_axes = "x,y,z"
    if conv.mag_axes == "auto":
        conv.mag_axes = "x,y,z"
    pa = parse_axes(conv.accel_axes, "--accel-axes")
    pm = parse_axes(conv.mag_axes, "--mag-axes")
    warns = improper_map_warnings(conv.accel_axes, conv.mag_axes, rec.gyro is not None)
    fw = pick("forward", forward)
    conv.forward = "x" if fw in (None, "auto") else str(fw).strip().lower().removeprefix("+")
    if conv.forward != "x":
        # A proper turn of both sensors alike: the board's forward axis becomes body x.
        f = forward_map(conv.forward)
        given = (conv.accel_axes, conv.mag_axes)
        pa, pm = f @ pa, f @ pm
        conv.accel_axes, conv.mag_axes = format_axes(pa), format_axes(pm)
        msgs.append(f"forward: heading, roll and pitch are those of the board's {conv.forward} axis (--forward "
                    f"{conv.forward}): the axis maps {given[0]} / {given[1]} become {conv.accel_axes} / "
                    f"{conv.mag_axes}, as recorded")
    conv.accel_scale = parse_scale(accel_scale if accel_scale is not None else fmt.get("accel_scale", 1.0),
                                   "--accel-scale")
    conv.mag_scale = parse_scale(mag_scale if mag_scale is not None else fmt.get("mag_scale", 1.0),
                                 "--mag-scale")
    accel = to_body_axes(rec.accel, pa)
    mag = to_body_axes(rec.mag, pm)
    # x / 1 and x * 1 are x exactly: a pass over the arrays saved for each factor that is 1.
    if conv.accel_scale != 1.0:
        accel = accel / conv.accel_scale
    if conv.mag_scale != 1.0:
        mag = mag / conv.mag_scale
    gyro = None if rec.gyro is None else to_body_axes(rec.gyro, pa)

    au = pick("accel_units", accel_units)
    if accel_units is None and "accel_units_from" in fmt:
        _stated_units_agree(rec, "accel_units", au, accel)
        msgs.append(f"accel-units: {au}, as {fmt['accel_units_from']} states; override with --accel-units")
    # One norm pass per sensor serves the checks below (and the heading's), while the rows keep their norms.
    acc_sizes = None
    if au == "auto":
        acc_sizes = RowSizes(accel)
        det = detect_accel_units(accel, acc_sizes)
        au = det.value
        conv.detected["accel_units"] = det.reason
        msgs.append(det.message("accel-units"))
    conv.accel_units = _choice("accel_units", au, AccelUnits)
    if conv.accel_units == AccelUnits.MPS2.value:
        accel = accel / STANDARD_GRAVITY
        acc_sizes = None

    mu = pick("mag_units", mag_units)
    if mag_units is None and "mag_units_from" in fmt:
        _stated_units_agree(rec, "mag_units", mu, mag)
        msgs.append(f"mag-units: {mu}, as {fmt['mag_units_from']} states; override with --mag-units")
    mag_sizes = None
    if mu == "auto":
        mag_sizes = RowSizes(mag)
        det = detect_mag_units(mag, mag_sizes)
        mu = det.value
        conv.detected["mag_units"] = det.reason
        msgs.append(det.message("mag-units"))
    conv.mag_units = _choice("mag_units", mu, MagUnits)
    to_gauss = TO_GAUSS[MagUnits(conv.mag_units)]
    if to_gauss != 1.0:
        mag = mag * to_gauss
        mag_sizes = None

    ac = pick("accel_convention", accel_convention)
    if ac == "auto":
        det = detect_accel_convention(accel, mag, inclination_deg)
        ac = det.value
        conv.detected["accel_convention"] = det.reason
        msgs.append(det.message("accel-convention"))
        south = hemisphere_warning(ac, inclination_deg)
        warns += [south] if south else []
    conv.accel_convention = _choice("accel_convention", ac, AccelConvention)
    down = accel if conv.accel_convention == AccelConvention.GRAVITY.value else -accel
    # -accel has the norms of accel, bit for bit.
    down_sizes = None if acc_sizes is None else acc_sizes.same_norms(down)

    fr = pick("frame", frame)
    if fr == "auto":
        # The axis nearer to down most of the time tells which way z points.
        ok = row_finite(down)
        zdown = median(down[:, 2][ok], overwrite=True) >= 0 if ok.any() else True
        fr = Frame.Z_DOWN.value if zdown else Frame.Z_UP.value
        conv.detected["frame"] = "median down-z " + ("positive" if zdown else "negative")
        msgs.append(f"frame: detected {fr} (body z points {'down' if zdown else 'up'} on average); "
                    "override with --frame z-down|z-up")
    conv.frame = _choice("frame", fr, Frame)
    down, mag, gyro, screened = screen(down, mag, gyro)
    # Screened rows are copies with NaN: their norms are new (RowSizes.of sees another array).
    down_sizes, mag_sizes = RowSizes.of(down, down_sizes), RowSizes.of(mag, mag_sizes)
    for v, what, opt, sizes in ((mag, "magnetometer", "--mag-units", mag_sizes),
                                (down, "accelerometer", "--accel-units", down_sizes)):
        why = mixed_units_reason(v, what, opt, sizes)
        if why:
            raise UserError(why)
    msgs.extend(screened)
    # After the units check: a stuck stretch is a fault of some rows, not of the file's units.
    stuck, said = stuck_rows(down, mag)
    if said:
        mag = mag.copy()
        mag[stuck] = np.nan
        mag_sizes = RowSizes.of(mag, mag_sizes)
        warns += [f"{rec.source}: {w}" if rec.source else w for w in said]
    return Normalised(rec.t, down, mag, gyro, conv, msgs, warns, down_sizes, mag_sizes)


def to_body_axes(v: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``v @ p.T``: a sensor's file columns onto body axes (``p`` from :func:`ecompass.conventions.parse_axes`).

    The identity map returns ``v`` itself when every value is finite and
    non-zero: there ``1 x + 0 y + 0 z`` is ``x`` exactly. A NaN or inf
    elsewhere in a row (``0 * inf`` is NaN) and ``-0.0`` (``-0 + 0`` is
    ``+0``) are where the product differs, so then it is computed. A 10^6-row
    log saves two passes and two fresh arrays.

    Parameters
    ----------
    v : numpy.ndarray, shape (N, 3)
        Readings in the file's axes, any unit.
    p : numpy.ndarray, shape (3, 3)
        Signed permutation, ``body = p @ file``.
    """
    if (p == _EYE).all() and v.dtype == np.float64 and v.ndim == 2 and np.isfinite(v).all() and (v != 0).all():
        return v
    return v @ p.T


_EYE = np.eye(3)


def improper_map_warnings(accel_axes: str, mag_axes: str, has_gyro: bool) -> list:
    """Warnings for axis maps with determinant -1 (reflections).

    A physical sensor's axes are right-handed, so a reflecting map mirrors
    the heading (h -> 360 - h or 180 - h) unless the file itself stores a
    left-handed set. Both maps reflecting alike is that case (a file with one
    axis negated); one alone turns one sensor into its mirror image.

    Parameters
    ----------
    accel_axes, mag_axes : str
        Axis maps (see :func:`ecompass.conventions.parse_axes`).
    has_gyro : bool
        Whether a gyro can settle the handedness (``ecompass inspect`` does).
    """
    out = []
    da = np.linalg.det(parse_axes(accel_axes, "--accel-axes"))
    dm = np.linalg.det(parse_axes(mag_axes, "--mag-axes"))
    check = ("ecompass inspect checks the handedness with the gyro" if has_gyro else
             "without a gyro only a known heading can check it")
    for name, spec, d in (("accel", accel_axes, da), ("mag", mag_axes, dm)):
        if d < 0 and not (da < 0 and dm < 0):
            out.append(f"--{name}-axes {spec} is a reflection (determinant -1): it makes a right-handed sensor "
                       f"its mirror image and the heading mirrored; {check}")
    if da < 0 and dm < 0:
        out.append(f"--accel-axes {accel_axes} and --mag-axes {mag_axes} are both reflections (determinant -1): "
                   f"right only if the file stores a left-handed set of axes; {check}")
    return out
