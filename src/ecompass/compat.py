"""The application note's 2-D eCompass, function for function.

This module re-implements the MATLAB scripts shipped with the IMU vendor's
application note (``magCal``, ``calcBankElevation``, ``calcHeading``,
``idHardIronCorrection``, ``applyHardIronCorrection``,
``idSoftIronCorrection``, ``applySoftIronCorrection``) under snake_case
names, taking and returning numpy arrays. It exists so that results can be
compared with the note and with code written against it; the rest of
ecompass calibrates in 3-D and is more accurate once the sensor tilts.

Conventions (the note's, Figure 1)
----------------------------------
* Frame: NED. Body x points forward (north when the heading is 0), y right
  (east), z down.
* Accelerometer: the *gravity* convention. A level sensor reads +1 g on +z,
  the axis that points down. Data from a real accelerometer (specific
  force, +1 g on the axis pointing up) must be negated first.
* Bank is the right-hand rotation about body +x: positive puts the right side
  (+y) down. ``bank = atan2(ay, az)``.
* Elevation is the right-hand rotation about +y. In NED a positive rotation
  about +y (east/right) raises the nose, so **nose up (body +x above the
  horizon) is positive elevation** and nose down is negative, as the note's
  Figure 2 says ("a negative rotation which will result in a negative
  elevation angle"). ``elevation = atan2(-ax, sqrt(ay**2 + az**2))``. This is
  the same sign as :func:`ecompass.heading.roll_pitch_deg`'s pitch.
* Heading is the right-hand rotation about +z (down): it grows from north
  toward east. From the tilt-compensated field, ``heading = atan2(-my, mx)``.
  It agrees with :func:`ecompass.heading.heading_deg` (the cross-product
  form) for gravity-convention data.
* Units: accelerometer in g (only its direction matters), magnetometer in
  Gauss, angles in radians.

Results
-------
Every function returns a :class:`Result`: a ``dict`` whose keys are also
attributes (``r.mx`` and ``r["mx"]``). The note's MATLAB structures have the
same field names, in snake_case (``x_offset``, ``scale_factor``).

Plotting
--------
With ``do_plot=True`` the functions draw the note's figures with matplotlib
(see :mod:`ecompass.plots`). When no display is available, or ``plot_dir``
is given, they are written as PNG files to ``plot_dir`` (default
``./ecompass-plots``) and the result gains a ``figures`` key listing the
files written. :func:`mag_cal` draws 13 figures (the note promises at least
11).

Deviations from the note
------------------------
* ``apply_hard_iron_correction`` takes the *tilt-compensated* ``mx, my`` and
  the offsets, ``(mx, my, x_offset, y_offset, heading_gt180, do_plot)``.
  The note prints the signature ``(bank, elevation, mx, my, mz,
  headingGT180, doPlot)``, a copy of ``calcHeading``'s that has no offsets in
  it, while its text says the function "applies the offsets determined in
  idHardIronCorrection to tilt compensated magnetometer data".
* ``apply_soft_iron_correction`` and ``id_soft_iron_correction`` accept
  ``heading_gt180`` / ``plot_dir`` as extra keyword arguments.
* ``theta`` is reported in (-pi/2, pi/2]: an axis has no direction, and the
  largest-radius sample may lie at either end of it. The correction is the
  same for ``theta`` and ``theta + pi``.
* The minor axis is the sample of *smallest* radius (the note's Figure 9
  point Q), so ``scale_factor = max(r) / min(r)``.
* :func:`mag_cal` also returns the calibration it found (``x_offset``,
  ``y_offset``, ``theta``, ``scale_factor``) beside ``mx``, ``my`` and
  ``heading``.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from .errors import UserError
from .fit.planar import note_hard_iron, note_soft_iron, soft_iron_matrix_2d

__all__ = [
    "Result",
    "MIN_CAL_ROWS",
    "mag_cal",
    "calc_bank_elevation",
    "calc_heading",
    "id_hard_iron_correction",
    "apply_hard_iron_correction",
    "id_soft_iron_correction",
    "apply_soft_iron_correction",
    "wrap_heading",
]

#: Fewest calibration rows :func:`mag_cal` accepts. The note asks for at
#: least a full 360 degree turn; fewer samples than this cannot show one.
MIN_CAL_ROWS = 8

TWO_PI = 2.0 * math.pi


class Result(dict):
    """A ``dict`` whose keys can also be read as attributes.

    ``r.mx`` is ``r["mx"]``; ``dict(r)``, ``r.keys()`` and ``**r`` work as
    for any mapping. Attributes are read-only; change entries as items.
    """

    __slots__ = ()

    def __getattr__(self, name: str) -> Any:
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    def __dir__(self):
        return sorted(set(dir(dict)) | {k for k in self if isinstance(k, str)})

    def __repr__(self) -> str:
        return f"Result({dict.__repr__(self)})"


# ------------------------------------------------------------------ helpers


def _arrays(what: str, **named) -> list[np.ndarray]:
    """Float arrays of one common shape, or a UserError naming ``what``."""
    try:
        arrs = [np.asarray(v, dtype=float) for v in named.values()]
    except (TypeError, ValueError) as exc:
        raise UserError(f"{what}: inputs must be numeric arrays ({exc})") from None
    shapes = {a.shape for a in arrs}
    if len(shapes) != 1:
        desc = ", ".join(f"{k} {a.shape}" for k, a in zip(named, arrs))
        raise UserError(f"{what}: inputs must all have the same shape, got {desc}")
    return arrs


def _check_finite(what: str, **named) -> None:
    for k, a in named.items():
        if a.size == 0:
            raise UserError(f"{what}: {k} is empty; give at least one sample")
        if not np.all(np.isfinite(a)):
            raise UserError(f"{what}: {k} has NaN or infinite values; remove those samples")


def wrap_heading(heading: np.ndarray, heading_gt180: bool = True) -> np.ndarray:
    """Wrap angles into the note's heading range.

    Parameters
    ----------
    heading : array_like
        Angles, radians, any range.
    heading_gt180 : bool, default True
        True for [0, 2*pi), False for (-pi, pi].

    Returns
    -------
    numpy.ndarray
        Wrapped angles, radians, same shape as ``heading``.
    """
    h = np.asarray(heading, dtype=float)
    if heading_gt180:
        h = np.mod(h, TWO_PI)
        # mod of a tiny negative rounds to exactly 2*pi
        return np.where(h >= TWO_PI, 0.0, h)
    h = np.mod(h + math.pi, TWO_PI) - math.pi  # [-pi, pi)
    return np.where(h <= -math.pi, math.pi, h)


def _heading(mx: np.ndarray, my: np.ndarray, heading_gt180: bool) -> np.ndarray:
    """Heading of body +x from a level (tilt-compensated) field, radians."""
    return wrap_heading(np.arctan2(-my, mx), heading_gt180)


def _writer(do_plot: bool, plot_dir):
    """A figure writer for this call, and whether this call owns it."""
    if not do_plot:
        return None, False
    from . import plots

    if isinstance(plot_dir, plots.FigureWriter):
        return plot_dir, False
    return plots.FigureWriter(plot_dir), True


def _finish(result: Result, writer, owned: bool) -> Result:
    if writer is not None and owned:
        result["figures"] = writer.finish()
    return result


# ------------------------------------------------------------------ tilt


def calc_bank_elevation(ax, ay, az) -> Result:
    """Bank and elevation from gravity-convention accelerometer data.

    Parameters
    ----------
    ax, ay, az : array_like, same shape
        Accelerometer x, y and z, in g (any common scale: only the direction
        is used). Gravity convention: a level sensor reads ``(0, 0, +1)``.

    Returns
    -------
    Result
        ``bank`` : numpy.ndarray, radians, in (-pi, pi]. Right-hand rotation
        about body +x, positive with the right side (+y) down;
        ``atan2(ay, az)``.
        ``elevation`` : numpy.ndarray, radians, in [-pi/2, pi/2]. Right-hand
        rotation about body +y, positive with the nose (+x) up, negative
        nose down (the note's Figure 2); ``atan2(-ax, hypot(ay, az))``.
        At elevation +-pi/2 the bank is undefined and returned as
        ``atan2(ay, az)`` of whatever remains.
    """
    ax, ay, az = _arrays("calc_bank_elevation", ax=ax, ay=ay, az=az)
    bank = np.arctan2(ay, az)
    elevation = np.arctan2(-ax, np.hypot(ay, az))
    return Result(bank=bank, elevation=elevation)


def _derotate(bank, elevation, mx, my, mz):
    """Remove bank (about x) first, then elevation (about y).

    The body field is ``m_b = Rx(bank)^T Ry(elevation)^T m_level``, so the
    level field is ``Ry(elevation) Rx(bank) m_b``.
    """
    cb, sb = np.cos(bank), np.sin(bank)
    ce, se = np.cos(elevation), np.sin(elevation)
    # bank removed: v = Rx(bank) m
    vy = cb * my - sb * mz
    vz = sb * my + cb * mz
    # elevation removed: h = Ry(elevation) v
    hx = ce * mx + se * vz
    hy = vy
    hz = -se * mx + ce * vz
    return hx, hy, hz


def calc_heading(bank, elevation, mx, my, mz, heading_gt180: bool = True,
                 do_plot: bool = False, plot_dir=None) -> Result:
    """Tilt-compensate the field and compute the heading.

    The field is rotated into the local level frame: bank is removed first
    (rotation by ``bank`` about x), then elevation (rotation by
    ``elevation`` about y). The result's x axis is the horizontal projection
    of body +x and its y axis is 90 degrees to the right of it.

    Parameters
    ----------
    bank : array_like
        Bank angles, radians (see :func:`calc_bank_elevation`).
    elevation : array_like
        Elevation angles, radians, nose up positive.
    mx, my, mz : array_like
        Magnetometer x, y and z in body axes, Gauss.
    heading_gt180 : bool, default True
        Heading in [0, 2*pi) if True, else in (-pi, pi].
    do_plot : bool, default False
        Draw the raw and tilt-compensated y-against-x field, the heading
        before and after compensation, and bank and elevation (3 figures).
    plot_dir : str, os.PathLike or ecompass.plots.FigureWriter, optional
        Where to write the figures (see :mod:`ecompass.plots`).

    Returns
    -------
    Result
        ``mx``, ``my`` : numpy.ndarray, tilt-compensated horizontal field,
        Gauss. ``heading`` : numpy.ndarray, radians, ``atan2(-my, mx)``
        growing from north toward east. ``figures`` : list of str, files
        written, when ``do_plot`` is true and figures were saved.
    """
    bank, elevation, mx, my, mz = _arrays(
        "calc_heading", bank=bank, elevation=elevation, mx=mx, my=my, mz=mz)
    hx, hy, _ = _derotate(bank, elevation, mx, my, mz)
    heading = _heading(hx, hy, heading_gt180)
    result = Result(mx=hx, my=hy, heading=heading)
    writer, owned = _writer(do_plot, plot_dir)
    if writer is not None:
        from . import plots

        plots.tilt_figures(writer, raw_mx=mx, raw_my=my, mx=hx, my=hy,
                           raw_heading=_heading(mx, my, heading_gt180),
                           heading=heading, bank=bank, elevation=elevation)
    return _finish(result, writer, owned)


# ------------------------------------------------------------------ hard iron


def id_hard_iron_correction(mx, my) -> Result:
    """Hard-iron offsets: the mid-range of the tilt-compensated field.

    Parameters
    ----------
    mx, my : array_like
        Tilt-compensated horizontal field, Gauss, from a turn of at least
        360 degrees.

    Returns
    -------
    Result
        ``x_offset``, ``y_offset`` : float, Gauss, ``(max + min) / 2`` of
        each axis (the note's Equations 1 and 2). Subtract them from ``mx``
        and ``my``.
    """
    mx, my = _arrays("id_hard_iron_correction", mx=mx, my=my)
    _check_finite("id_hard_iron_correction", mx=mx, my=my)
    xo, yo = note_hard_iron(mx, my)
    return Result(x_offset=float(xo), y_offset=float(yo))


def apply_hard_iron_correction(mx, my, x_offset, y_offset, heading_gt180: bool = True,
                               do_plot: bool = False, plot_dir=None) -> Result:
    """Subtract the hard-iron offsets from tilt-compensated data.

    Deviation from the note: its printed signature, ``(bank, elevation, mx,
    my, mz, headingGT180, doPlot)``, has no offsets in it; this function
    takes the tilt-compensated field (``calc_heading(...).mx``/``.my``) and
    the offsets from :func:`id_hard_iron_correction`, as the note's text
    describes.

    Parameters
    ----------
    mx, my : array_like
        Tilt-compensated horizontal field, Gauss.
    x_offset, y_offset : float
        Hard-iron offsets, Gauss.
    heading_gt180 : bool, default True
        Heading in [0, 2*pi) if True, else in (-pi, pi].
    do_plot : bool, default False
        Draw one figure: y against x before and after the correction.
    plot_dir : str, os.PathLike or ecompass.plots.FigureWriter, optional
        Where to write the figures.

    Returns
    -------
    Result
        ``mx``, ``my`` : numpy.ndarray, corrected field, Gauss.
        ``heading`` : numpy.ndarray, radians.
    """
    mx, my = _arrays("apply_hard_iron_correction", mx=mx, my=my)
    xo, yo = float(x_offset), float(y_offset)
    cx, cy = mx - xo, my - yo
    result = Result(mx=cx, my=cy, heading=_heading(cx, cy, heading_gt180))
    writer, owned = _writer(do_plot, plot_dir)
    if writer is not None:
        from . import plots

        plots.hard_iron_figure(writer, mx, my, cx, cy, xo, yo)
    return _finish(result, writer, owned)


# ------------------------------------------------------------------ soft iron


def id_soft_iron_correction(mx, my, do_plot: bool = False, plot_dir=None) -> Result:
    """Soft-iron ellipse: major-axis angle and major/minor scale factor.

    The data must be tilt- and hard-iron-corrected (ellipse centred on the
    origin). The radius ``r = sqrt(mx**2 + my**2)`` (the note's Equation 3)
    of every sample is computed.

    * The **major axis** is the sample of largest radius; ``theta`` is its
      angle from +x.
    * The **minor axis** is the sample of *smallest* radius (point Q of the
      note's Figure 9). For a centred ellipse the smallest radius lies on the
      minor axis, whatever its angle, so this needs no assumption that the
      minor axis is exactly perpendicular to the sampled major axis.
    * ``scale_factor = max(r) / min(r)`` (the note's Equation 6).

    Parameters
    ----------
    mx, my : array_like
        Tilt- and hard-iron-corrected horizontal field, Gauss.
    do_plot : bool, default False
        Draw two figures: the uncorrected ellipse with its major and minor
        axes and its magnitude, and the corrected circle with its magnitude.
    plot_dir : str, os.PathLike or ecompass.plots.FigureWriter, optional
        Where to write the figures.

    Returns
    -------
    Result
        ``theta`` : float, radians in (-pi/2, pi/2], angle of the major axis
        from +x (counter-clockwise in the x-y plot).
        ``scale_factor`` : float, dimensionless, >= 1.
    """
    mx, my = _arrays("id_soft_iron_correction", mx=mx, my=my)
    _check_finite("id_soft_iron_correction", mx=mx, my=my)
    mx, my = mx.ravel(), my.ravel()
    r = np.hypot(mx, my)
    if np.min(r) <= 0.0:
        raise UserError("id_soft_iron_correction: a sample has zero horizontal field, so the "
                        "major/minor ratio is infinite; remove it or correct hard iron first")
    theta, scale = note_soft_iron(mx, my)
    # an axis has no direction: report it in (-pi/2, pi/2]
    if theta > math.pi / 2:
        theta -= math.pi
    elif theta <= -math.pi / 2:
        theta += math.pi
    result = Result(theta=float(theta), scale_factor=float(scale))
    writer, owned = _writer(do_plot, plot_dir)
    if writer is not None:
        from . import plots

        k_min = int(np.argmin(r))
        cx, cy = _soft_iron(mx, my, theta, scale)
        plots.soft_iron_id_figures(writer, mx, my, cx, cy, theta=theta,
                                   r_major=float(np.max(r)), minor_xy=(mx[k_min], my[k_min]))
    return _finish(result, writer, owned)


def _soft_iron(mx, my, theta, scale):
    m = soft_iron_matrix_2d(theta, scale)
    return m[0, 0] * mx + m[0, 1] * my, m[1, 0] * mx + m[1, 1] * my


def apply_soft_iron_correction(mx, my, theta, scale_factor, do_plot: bool = False,
                               heading_gt180: bool = True, plot_dir=None) -> Result:
    """Turn the soft-iron ellipse into a circle.

    Three steps, as in the note (Equations 4-6):

    1. rotate the data by ``-theta`` so the major axis lies on +x;
    2. divide x by ``scale_factor`` (the major axis shrinks onto the minor);
    3. rotate back by ``+theta``.

    That is ``[mx, my] <- R(theta) diag(1/scale_factor, 1) R(-theta) [mx, my]``
    (:func:`ecompass.fit.planar.soft_iron_matrix_2d`). The circle's radius is
    the ellipse's minor semi-axis.

    Parameters
    ----------
    mx, my : array_like
        Tilt- and hard-iron-corrected horizontal field, Gauss.
    theta : float
        Angle of the ellipse major axis from +x, radians.
    scale_factor : float
        Major/minor axis ratio, dimensionless, > 0.
    do_plot : bool, default False
        Draw one figure with four plots: uncorrected y against x and
        magnitude, corrected y against x and magnitude.
    heading_gt180 : bool, default True
        Heading in [0, 2*pi) if True, else in (-pi, pi]. Not in the note's
        signature, which always uses the default.
    plot_dir : str, os.PathLike or ecompass.plots.FigureWriter, optional
        Where to write the figures.

    Returns
    -------
    Result
        ``mx``, ``my`` : numpy.ndarray, corrected field, Gauss.
        ``heading`` : numpy.ndarray, radians.
    """
    mx, my = _arrays("apply_soft_iron_correction", mx=mx, my=my)
    theta, scale = float(theta), float(scale_factor)
    if not (math.isfinite(theta) and math.isfinite(scale) and scale > 0):
        raise UserError(f"apply_soft_iron_correction: need a finite theta and a positive scale "
                        f"factor, got theta={theta!r}, scale_factor={scale!r}")
    cx, cy = _soft_iron(mx, my, theta, scale)
    result = Result(mx=cx, my=cy, heading=_heading(cx, cy, heading_gt180))
    writer, owned = _writer(do_plot, plot_dir)
    if writer is not None:
        from . import plots

        plots.soft_iron_apply_figure(writer, mx, my, cx, cy)
    return _finish(result, writer, owned)


# ------------------------------------------------------------------ top level


def _split(what: str, data, min_rows: int):
    try:
        d = np.asarray(data, dtype=float)
    except (TypeError, ValueError) as exc:
        raise UserError(f"mag_cal: {what} must be a numeric N x 6 array ({exc})") from None
    if d.ndim != 2 or d.shape[1] != 6:
        raise UserError(f"mag_cal: {what} must be N x 6 (ax ay az mx my mz), got shape {d.shape}")
    if d.shape[0] < min_rows:
        raise UserError(f"mag_cal: {what} has {d.shape[0]} rows, need at least {min_rows} "
                        "(a turn of at least 360 degrees)" if min_rows > 1 else
                        f"mag_cal: {what} has no rows")
    return [d[:, i] for i in range(6)]


def mag_cal(cal_data, sens_data, heading_gt180: bool = True, do_plot: bool = False,
            plot_dir=None) -> Result:
    """The note's ``magCal``: find tilt, hard and soft iron on one data set, apply to another.

    On ``cal_data``: tilt compensation (:func:`calc_bank_elevation`,
    :func:`calc_heading`), then hard iron (:func:`id_hard_iron_correction`,
    :func:`apply_hard_iron_correction`), then soft iron
    (:func:`id_soft_iron_correction`). The same steps, with the offsets,
    ``theta`` and ``scale_factor`` found, are then applied to ``sens_data``
    (with its own tilt). The order matters: tilt, hard iron, soft iron.

    The method is 2-D: it assumes the distortion lies in the level plane, so
    it is accurate only when the calibration and the use are both near level.

    Parameters
    ----------
    cal_data : array_like, shape (N, 6)
        Columns ``ax ay az`` (g, gravity convention: +1 g on the axis
        pointing down) and ``mx my mz`` (Gauss), in the NED body frame (x
        forward, y right, z down). At least a 360 degree turn, at least
        :data:`MIN_CAL_ROWS` rows, all finite.
    sens_data : array_like, shape (M, 6)
        Data to correct, same columns and units. Rows with NaN give NaN.
    heading_gt180 : bool, default True
        Heading in [0, 2*pi) if True, else in (-pi, pi].
    do_plot : bool, default False
        Draw the note's figures (13: tilt, hard and soft iron on the
        calibration data, then on the corrected data, then the heading and
        the magnitude before and after).
    plot_dir : str or os.PathLike, optional
        Directory for the PNG files. Without it, figures are shown on screen
        when a display is available and written to ``./ecompass-plots``
        otherwise.

    Returns
    -------
    Result
        ``mx``, ``my`` : numpy.ndarray, shape (M,), corrected horizontal
        field of ``sens_data``, Gauss.
        ``heading`` : numpy.ndarray, shape (M,), radians.
        ``x_offset``, ``y_offset`` : float, hard-iron offsets, Gauss.
        ``theta`` : float, soft-iron major-axis angle, radians.
        ``scale_factor`` : float, soft-iron major/minor ratio.
        ``figures`` : list of str, PNG files written (only with ``do_plot``).

    Raises
    ------
    UserError
        For data that are not N x 6, too short, or not finite.
    """
    cax, cay, caz, cmx, cmy, cmz = _split("cal_data", cal_data, MIN_CAL_ROWS)
    sax, say, saz, smx, smy, smz = _split("sens_data", sens_data, 1)
    _check_finite("mag_cal", cal_data=np.stack([cax, cay, caz, cmx, cmy, cmz]))
    if np.any(np.hypot(np.hypot(cax, cay), caz) == 0):
        raise UserError("mag_cal: cal_data has rows with a zero accelerometer vector; remove them")

    writer, owned = _writer(do_plot, plot_dir)
    if writer is not None:
        writer.prefix = "cal"

    # identify on the calibration data
    be = calc_bank_elevation(cax, cay, caz)
    tilt = calc_heading(be.bank, be.elevation, cmx, cmy, cmz, heading_gt180,
                        do_plot, writer)
    hi = id_hard_iron_correction(tilt.mx, tilt.my)
    hard = apply_hard_iron_correction(tilt.mx, tilt.my, hi.x_offset, hi.y_offset,
                                      heading_gt180, do_plot, writer)
    si = id_soft_iron_correction(hard.mx, hard.my, do_plot, writer)

    # apply to the sensor data
    if writer is not None:
        writer.prefix = "sens"
    be_s = calc_bank_elevation(sax, say, saz)
    tilt_s = calc_heading(be_s.bank, be_s.elevation, smx, smy, smz, heading_gt180,
                          do_plot, writer)
    hard_s = apply_hard_iron_correction(tilt_s.mx, tilt_s.my, hi.x_offset, hi.y_offset,
                                        heading_gt180, do_plot, writer)
    soft_s = apply_soft_iron_correction(hard_s.mx, hard_s.my, si.theta, si.scale_factor,
                                        do_plot, heading_gt180, writer)

    if writer is not None:
        from . import plots

        writer.prefix = "result"
        plots.summary_figures(writer, raw_heading=_heading(smx, smy, heading_gt180),
                              tilt_heading=tilt_s.heading, heading=soft_s.heading,
                              raw_mx=smx, raw_my=smy, mx=soft_s.mx, my=soft_s.my)

    result = Result(mx=soft_s.mx, my=soft_s.my, heading=soft_s.heading,
                    x_offset=hi.x_offset, y_offset=hi.y_offset,
                    theta=si.theta, scale_factor=si.scale_factor)
    return _finish(result, writer, owned)
