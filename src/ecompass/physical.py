"""Physical bounds a calibration must meet; outside them the conventions are wrong, not the sensor.

A fit can absorb a wrong axis map or accelerometer sign: a 180-degree
"alignment" rotation undoes a sign, a dip angle of -66 deg in the northern
hemisphere comes from a mirrored frame. Such results are refused here, with
the option that fixes them, instead of being written:

* the dip angle must have the expected sign (positive = field below the
  horizon: the northern hemisphere unless ``--inclination``/``--location``
  say otherwise) once it exceeds :data:`DIP_SIGN_MIN_DEG`;
* the quasi-static dip angle may not vary by more than :data:`MAX_DIP_SPREAD_DEG`
  (standard deviation): the Earth's field keeps a fixed angle to gravity;
* the magnetometer-to-accelerometer rotation, fitted or only tested, may not
  exceed :data:`MAX_ALIGNMENT_DEG`;
* the field strength must be the Earth's, :data:`EARTH_FIELD_G`, and the units that
  would put it there are named.
"""
from __future__ import annotations

import warnings

import numpy as np

from .conventions import STANDARD_GRAVITY, TO_GAUSS, MagUnits
from .median import median
from .rows import RowSizes

#: |dip| (degrees) from which its sign is trusted; nearer the magnetic equator either sign is real.
DIP_SIGN_MIN_DEG = 10.0
#: Largest dip-angle standard deviation (degrees, quasi-static samples) of a right convention.
#: Real recordings leave 1-5 deg (BROAD trial 01: 2.5 deg); a wrong axis map leaves tens of degrees.
MAX_DIP_SPREAD_DEG = 10.0
#: Largest magnetometer-to-accelerometer rotation, degrees. Two chips on one board are aligned
#: to 1-2 deg by their packages and placement, and a separate magnetometer module mounted by hand
#: to a few degrees; axis-map and sign errors are multiples of 90 deg. 10 deg keeps a margin for
#: hand-mounted modules and still catches every axis-map error.
MAX_ALIGNMENT_DEG = 10.0
#: Smallest rotation angle of an axis-map or sign error: a proper map of the axes turns by 90, 120 or
#: 180 deg, and one partly taken up by the other parameters still by far more than this.
AXIS_ERROR_MIN_DEG = 45.0
#: The Earth's field strength at the surface, Gauss (World Magnetic Model extremes, rounded out).
EARTH_FIELD_G = (0.22, 0.67)
#: A typical mid-latitude field, Gauss, for a first guess at a raw magnetometer's scale.
TYPICAL_FIELD_G = 0.5
#: Warn when the fitted field differs from the World Magnetic Model's by more than this factor.
WMM_RATIO_WARN = 1.15
#: With the World Magnetic Model's field at the site given, a measured field within this factor of it is
#: taken as the site's, in the right units, even outside :data:`EARTH_FIELD_G` (strong local anomalies reach
#: 2-3x; a units mistake is a factor of 10 or more).
SITE_FIELD_FACTOR = 3.0
#: Median |a| (g) of any recording of a sensor that is not in free fall or a centrifuge.
ACCEL_RANGE_G = (0.8, 1.25)
#: A raw (uncalibrated) field's median magnitude, Gauss, in its right units: the Earth's widened by
#: the hard iron and a magnet beside the sensor (about 3x). A units mistake is a factor of 10 or more.
RAW_FIELD_G = (0.07, 2.0)
#: A raw accelerometer's median magnitude, g, in the units a file's header states (widened for vibration).
STATED_ACCEL_G = (0.3, 3.0)


def accel_range_reason(median_g: float, accel_units: str, accel_scale: float = 1.0) -> str | None:
    """Why a median |a| is not gravity's, and the option that fixes it (None when it is).

    Parameters
    ----------
    median_g : float
        Median |a| after the units and scale, g.
    accel_units : str
        Units the accelerometer was read in.
    accel_scale : float
        Counts per unit it was read with.
    """
    lo, hi = ACCEL_RANGE_G
    if lo <= median_g <= hi:
        return None
    raw = median_g * (STANDARD_GRAVITY if accel_units == "m/s2" else 1.0) * accel_scale
    # The same numbers read in the other unit (g against m/s^2, a factor of 9.81).
    other, factor = ("g", STANDARD_GRAVITY) if accel_units == "m/s2" else ("m/s2", 1.0 / STANDARD_GRAVITY)
    if raw > 20:
        hint = f"for raw integer readings give --accel-units g --accel-scale {raw:.5g} (counts per g)"
    elif lo <= median_g * factor <= hi:
        hint = f"the file is probably in {other} (--accel-units {other})"
    else:
        hint = "check --accel-units and --accel-scale"
    return (f"the accelerometer reads {median_g:.4g} g (median |a|, read as {accel_units}); at rest and in "
            f"ordinary motion it is about 1 g: {hint}")


def units_that_fit(field_g: float, mag_units: str) -> list:
    """Magnetometer units that would put ``field_g`` (read in ``mag_units``) in :data:`EARTH_FIELD_G`."""
    here = TO_GAUSS[MagUnits(mag_units)]
    out = []
    for u in MagUnits:
        f = field_g * TO_GAUSS[u] / here
        if u.value != mag_units and EARTH_FIELD_G[0] <= f <= EARTH_FIELD_G[1]:
            out.append(u.value)
    return out


def field_range_reason(field_g: float, mag_units: str, spread_pct: float | None = None) -> str | None:
    """Why a field strength is not the Earth's, and what to give instead (None when it is).

    Parameters
    ----------
    field_g : float
        Field strength after the unit conversion, Gauss.
    mag_units : str
        Units the magnetometer was read in.
    spread_pct : float, optional
        Relative spread of the field magnitude, %, to recognise normalised data.
    """
    lo, hi = EARTH_FIELD_G
    if not np.isfinite(field_g):
        return "the field strength is not a finite number"
    if lo <= field_g <= hi:
        return None
    what = (f"the field strength is {field_g:.4g} G reading the magnetometer as {mag_units}; the Earth's is "
            f"{lo}-{hi} G")
    if 0.9 <= field_g <= 1.1 and mag_units == MagUnits.GAUSS.value:
        return (what + ": the magnetometer looks normalised to unit length (no unit); give the physical units, "
                "or --mag-scale 1/F (counts per Gauss) with F the site's field in Gauss (ecompass field "
                "--location LAT,LON)")
    fits = units_that_fit(field_g, mag_units)
    if fits:
        return what + f": the file is probably in {' or '.join(fits)} (--mag-units {fits[0]})"
    return what + ": check --mag-units, or give --mag-scale (counts per unit) for raw integer readings"


def convention_reasons(quality: dict, details: dict, inclination_deg: float | None = None) -> list:
    """Reasons to refuse a fit whose dip or alignment say the conventions are wrong.

    Parameters
    ----------
    quality : dict
        The fit's quality (``dip_deg``, ``dip_spread_deg``, degrees).
    details : dict
        The fit's details (``alignment_deg`` or ``alignment_tested_deg``, degrees).
    inclination_deg : float, optional
        Expected inclination, degrees, positive down (sets the expected dip sign).

    Returns
    -------
    list of str
        Empty when the fit is physically plausible.
    """
    fix = ("run ecompass inspect on this file and use the --mag-axes, --accel-axes and --accel-convention "
           "it suggests")
    out = []
    dip = quality.get("dip_deg")
    expect_down = True if inclination_deg is None else inclination_deg >= 0
    if dip is not None and np.isfinite(dip) and abs(dip) >= DIP_SIGN_MIN_DEG and (dip > 0) != expect_down:
        where = ("the northern hemisphere is assumed (give --inclination or --location for the southern)"
                 if inclination_deg is None else f"--inclination {inclination_deg:+.1f} deg expects "
                                                 f"{'down' if expect_down else 'up'}")
        out.append(f"dip angle {dip:+.1f} deg: the field points {'up' if dip < 0 else 'down'} where "
                   f"{where}: the accelerometer sign or an axis map is wrong; {fix}")
    spread = quality.get("dip_spread_deg")
    if spread is not None and np.isfinite(spread) and spread > MAX_DIP_SPREAD_DEG:
        out.append(f"dip angle varies by {spread:.1f} deg (std, quasi-static samples; a right axis map leaves "
                   f"under {MAX_DIP_SPREAD_DEG:.0f} deg): the magnetometer axes do not match the "
                   f"accelerometer's; {fix}")
    if dip is not None and np.isfinite(dip) and abs(dip) > 90.0 - MIN_FIELD_TILT_DEG:
        out.append(f"dip angle {dip:+.1f} deg: the field is within {MIN_FIELD_TILT_DEG:.0f} deg of the vertical, so "
                   "it has no horizontal part to give a heading; no calibration can make one (at a magnetic "
                   "pole a compass does not work)")
    ang = details.get("alignment_deg", details.get("alignment_tested_deg"))
    tested_only = "alignment_deg" not in details
    if ang is not None and np.isfinite(ang) and ang > MAX_ALIGNMENT_DEG and tested_only \
            and quality.get("model") in ("none", "offset") and ang < AXIS_ERROR_MIN_DEG:
        # Such a model leaves the soft iron in the field, and a rotation tested beside it takes up part of it:
        # the angle is neither a mounting's nor an axis map's.
        resid = quality.get("residual_after_pct")
        left = f" (it leaves {resid:.1f} % of field-strength residual)" if isinstance(resid, float) else ""
        out.append(f"model: the magnetometer-to-accelerometer rotation tested beside the {quality['model']} model is "
                   f"{ang:.1f} deg: more than chips or a mounted module are turned by ({MAX_ALIGNMENT_DEG:.0f} deg) "
                   f"and less than an axis-map or sign error turns ({AXIS_ERROR_MIN_DEG:.0f} deg and more); that "
                   f"model cannot hold soft iron{left}, and the rotation takes up part of it: fit a model that "
                   "holds it (--model diagonal or full, or leave --model out); if that too needs a rotation above "
                   f"{MAX_ALIGNMENT_DEG:.0f} deg, {fix}")
    elif ang is not None and np.isfinite(ang) and ang > MAX_ALIGNMENT_DEG:
        out.append(f"the magnetometer-to-accelerometer rotation is {ang:.1f} deg; chips on a board or a "
                   f"mounted module are aligned within {MAX_ALIGNMENT_DEG:.0f} deg, so this is an axis-map or "
                   f"sign error, not a misalignment; {fix}")
    return out


def hemisphere_warning(accel_convention: str, inclination_deg: float | None) -> str | None:
    """A warning when the accelerometer sign was decided as ``gravity`` only by assuming the northern hemisphere.

    Real sensors read +1 g on the upward axis (specific force); data that read
    as ``gravity`` under the northern assumption are what a real sensor gives in
    the southern hemisphere, where that choice mirrors every heading.

    Parameters
    ----------
    accel_convention : str
        The detected sign.
    inclination_deg : float or None
        The site's inclination, degrees, positive down, when known (then nothing is assumed).
    """
    if accel_convention != "gravity":
        return None
    if inclination_deg is not None:
        if inclination_deg >= 0:
            return None
        # The mirror case: the site, not the data, chose the sign. A northern recording given a southern
        # --location (a sign dropped, latitude and longitude swapped) looks exactly like this.
        return (f"accel-convention: gravity (+1 g on the downward axis) was chosen only because the site's field "
                f"points up (inclination {inclination_deg:+.1f} deg, southern hemisphere); read as real sensors "
                "read (+1 g upward), the data's field points down, as in the northern hemisphere: if this sensor "
                "reads +1 g upward, the location is wrong (its sign? latitude first), and every heading here is "
                "mirrored; give the right --location, or --accel-convention gravity if the sensor reads +1 g "
                "downward")
    return ("accel-convention: gravity (+1 g on the downward axis) was chosen only because the field is assumed "
            "to point down, as in the northern hemisphere; real sensors read +1 g upward, and a real sensor in "
            "the southern hemisphere looks exactly like this, with every heading mirrored: give --location "
            "LAT,LON (or --inclination DEG) for the site, or --accel-convention")


#: Degrees the field's measured dip may differ from the World Magnetic Model's inclination at the site given:
#: steel and buildings move it by a few (BROAD's lab: 67-71 deg against the model's 68), a wrong site by tens.
SITE_DIP_TOLERANCE_DEG = 10.0


def site_dip_reason(dip_deg: float, inclination_deg: float, samples: int) -> str | None:
    """Why the data disagree with the site's inclination, or None within :data:`SITE_DIP_TOLERANCE_DEG`.

    Parameters
    ----------
    dip_deg : float
        The field's median dip in the data (quasi-static samples), degrees, positive down.
    inclination_deg : float
        The World Magnetic Model's inclination at ``--location``, degrees, positive down.
    samples : int
        Samples the median is over.
    """
    if not (np.isfinite(dip_deg) and abs(dip_deg - inclination_deg) > SITE_DIP_TOLERANCE_DEG):
        return None
    return (f"--location: the World Magnetic Model's inclination there is {inclination_deg:+.1f} deg, but the field "
            f"in the data dips {dip_deg:+.1f} deg (median of {samples} quasi-static samples): "
            f"{abs(dip_deg - inclination_deg):.0f} deg apart, where steel or a building moves it by a few; the "
            "declination and the disturbance test would be another place's: check the location (latitude "
            "first, then longitude; the signs), or leave --location out")


#: Rows from which a column that never changes is a dead axis (fewer: a short still capture may hold one).
DEAD_AXIS_MIN_ROWS = 500
#: Degrees the other sensor's direction must turn through for a constant column to be impossible.
DEAD_AXIS_TURN_DEG = 20.0
#: Rows the dead-axis screen looks at first (evenly thinned); only a column constant there is read in full.
DEAD_AXIS_SCREEN_ROWS = 4096


def _turn_deg(v: np.ndarray) -> float:
    """Largest angle (degrees) between the directions of the rows of ``v`` and their mean direction."""
    n = np.linalg.norm(v, axis=1)
    ok = np.isfinite(n) & (n > 0)
    if not ok.any():
        return 0.0
    u = v[ok] / n[ok, None]
    mean = u.mean(axis=0)
    if not np.linalg.norm(mean) > 0:
        return 180.0
    c = u @ (mean / np.linalg.norm(mean))
    return float(np.degrees(np.arccos(np.clip(c.min(), -1.0, 1.0))))


def dead_axis_reason(accel: np.ndarray, mag: np.ndarray, columns: dict | None = None) -> str | None:
    """Why a magnetometer column that holds one value on every row, while the accelerometer turns, is no reading.

    A real axis of a turning sensor changes with the turn (and has noise besides): a column that never
    changes is a dead axis or a column the logger did not write, and the heading from the two others is
    wrong everywhere.

    Parameters
    ----------
    accel, mag : numpy.ndarray, shape (N, 3)
        The file's accelerometer and magnetometer columns, any units.
    columns : dict, optional
        The file's column names by key (``{"mx": "mag_x", ...}``), for the message.
    """
    n = len(mag)
    # The magnetometer only: a constant accelerometer axis can be a level sensor's (and a synthetic table's),
    # and the accelerometer's turn is what says the sensor moved.
    step = max(1, n // DEAD_AXIS_SCREEN_ROWS)
    sub = mag[::step]
    if n < DEAD_AXIS_MIN_ROWS or not np.isfinite(sub).any():
        return None
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)        # an all-NaN column: no reading, said elsewhere
        ptp = np.nanmax(sub, axis=0) - np.nanmin(sub, axis=0)
    for j in np.flatnonzero(ptp == 0):
        col = mag[:, j]
        fin = col[np.isfinite(col)]
        if fin.size < DEAD_AXIS_MIN_ROWS or not np.all(fin == fin[0]):
            continue
        turn = _turn_deg(accel[::step])
        if turn < DEAD_AXIS_TURN_DEG:
            return None
        name = (columns or {}).get("m" + "xyz"[j], "m" + "xyz"[j])
        return (f"column {name!r} (magnetometer {'xyz'[j]}) holds {fin[0]:g} on all {fin.size} rows while the "
                f"sensor turns (the accelerometer's direction moves by {turn:.0f} deg): a dead axis, or a column "
                "the logger never wrote, and a heading from the other two axes is wrong everywhere; fix the "
                "logger or the file")
    return None


#: Share of rows on which each magnetometer axis keeps its usual sign from which the field holds an offset
#: larger than the Earth's, when the sensor turns through OFFSET_TURN_DEG or more.
OFFSET_SIGN_SHARE = 0.995
OFFSET_TURN_DEG = 60.0
#: Rows the offset screen looks at (evenly thinned).
OFFSET_SCREEN_ROWS = 20000


def offset_field_reason(down: np.ndarray, mag: np.ndarray) -> str | None:
    """Why an uncalibrated field whose three axes never change sign while the sensor turns gives no heading.

    The Earth's field turns with the sensor as gravity does; turned by more than
    :data:`OFFSET_TURN_DEG` from its mean attitude, some axis of it changes sign. Axes that all keep their
    sign hold an offset larger than the field (raw counts whose zero is at mid-range, 0-4096; strong hard
    iron), and the heading from them points at the offset, not north.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, g.
    mag : numpy.ndarray, shape (N, 3)
        The field as recorded (no calibration), body axes, any units.
    """
    n = len(mag)
    if n < DEAD_AXIS_MIN_ROWS:
        return None
    step = max(1, n // OFFSET_SCREEN_ROWS)
    # One gather of the thinned rows: the checks below then read contiguous memory.
    m, d = np.ascontiguousarray(mag[::step]), np.ascontiguousarray(down[::step])
    ok = np.all(np.isfinite(m), axis=1) & np.all(np.isfinite(d), axis=1)
    m, d = m[ok], d[ok]
    if len(m) < DEAD_AXIS_MIN_ROWS // step:
        return None
    pos = np.mean(m > 0, axis=0)
    same = np.maximum(pos, np.mean(m < 0, axis=0))
    if not np.all(same >= OFFSET_SIGN_SHARE):
        return None
    turn = _turn_deg(d)
    if turn < OFFSET_TURN_DEG:
        return None
    signs = ", ".join(f"m{'xyz'[j]} {'> 0' if pos[j] >= 0.5 else '< 0'}" for j in range(3))
    return (f"the magnetometer keeps one sign on every axis ({signs} on {100 * same.min():.1f} % of the rows or "
            f"more) while the sensor turns (the accelerometer's direction moves by {turn:.0f} deg): the field as "
            "recorded holds an offset larger than the Earth's (raw counts with their zero at mid-range, or strong "
            "hard iron), and a heading from it points at the offset; run ecompass calibrate on a recording turned "
            "through many orientations, and give --cal")


#: A row whose magnitude differs from the file's median by more than this factor is in other units.
#: Hard iron and a magnet beside the sensor change |m| by up to about 3x (BROAD trial 32: 2.3x).
MIXED_UNITS_FACTOR = 8.0
#: Share of such rows from which the file is refused as mixing units.
MIXED_UNITS_SHARE = 0.02
#: The field within this angle of the vertical has no usable horizontal part: no heading. The World
#: Magnetic Model's blackout zone (horizontal field below 2000 nT of a ~57 000 nT polar field) is 2 deg.
MIN_FIELD_TILT_DEG = 2.0


def mixed_units_reason(v: np.ndarray, what: str, option: str, sizes=None) -> str | None:
    """Why the magnitudes of one sensor's rows say the file mixes units (None when they do not).

    Parameters
    ----------
    v : numpy.ndarray, shape (N, 3)
        One sensor's readings after the unit conversion (Gauss or g).
    what : str
        The sensor's name for the message.
    option : str
        The units option to name.
    sizes : ecompass.rows.RowSizes, optional
        The row norms of ``v``, when the caller has them (the same result, from those).
    """
    sizes = RowSizes.of(v, sizes)
    n = sizes.finite(nonzero=True)
    if n.size < 20:
        return None
    med = sizes.median(nonzero=True)
    r = n / med
    far = (r > MIXED_UNITS_FACTOR) | (r < 1.0 / MIXED_UNITS_FACTOR)
    share = float(np.mean(far))
    if share <= MIXED_UNITS_SHARE:
        return None
    typical = median(r[far], overwrite=True)
    return (f"{what}: {int(far.sum())} of {n.size} rows ({100 * share:.0f} %) differ from the median magnitude "
            f"by a factor of about {typical:.3g}: the file mixes units (or columns); one calibration cannot hold "
            f"for both, so fix the file (one unit per column) and give {option}")


def field_tilt_deg(down: np.ndarray, mag: np.ndarray, down_sizes=None, mag_sizes=None) -> np.ndarray:
    """Angle between the field and the vertical (either way), degrees; NaN where undefined.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, g.
    mag : numpy.ndarray, shape (N, 3)
        Field, Gauss.
    down_sizes, mag_sizes : ecompass.rows.RowSizes, optional
        Their row norms, when the caller has them (the same result, from those).
    """
    d = np.asarray(down, float)
    m = np.asarray(mag, float)
    dn, mn = RowSizes.of(down, down_sizes).norms, RowSizes.of(mag, mag_sizes).norms
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        c = np.abs(np.einsum("ij,ij->i", d, m)) / (dn * mn)
    return np.degrees(np.arccos(np.clip(c, 0.0, 1.0)))


#: Body +x within 90 - this of the vertical (|pitch| beyond it) has an ill-defined, noisy heading.
X_VERTICAL_PITCH_DEG = 60.0
#: Warn when more than this share of the rows is so.
X_VERTICAL_SHARE = 0.5


def x_vertical_warning(rows_x_vertical: int, rows: int) -> str | None:
    """A warning when body +x is near vertical for most rows (None otherwise).

    Parameters
    ----------
    rows_x_vertical : int
        Rows with |pitch| beyond :data:`X_VERTICAL_PITCH_DEG`.
    rows : int
        All rows.
    """
    if rows == 0 or rows_x_vertical <= X_VERTICAL_SHARE * rows:
        return None
    return (f"body +x is within {90 - X_VERTICAL_PITCH_DEG:.0f} deg of the vertical in {rows_x_vertical} of {rows} "
            f"rows ({100 * rows_x_vertical / rows:.0f} %): the heading of +x is ill-defined and noisy there. For a "
            "board mounted upright, name the axis that points forward: --forward z (or -z, y, ...) at calibrate "
            "and heading time (README: 'Forward axis')")


def recorded_units_check(down: np.ndarray, mag: np.ndarray, accel_units: str, accel_scale: float,
                         mag_units: str, source: str, calibrated: bool, down_sizes=None, mag_sizes=None) -> list:
    """Refuse an accelerometer whose units cannot be gravity's; warn of a raw field in no Earth's units.

    For the heading. The accelerometer's magnitude feeds the quasi-static share and the fusion
    filter's rest detection, so units that put its median outside :data:`ACCEL_RANGE_G` are
    refused. The heading's direction does not depend on the magnetometer's units, but the field
    strengths it reports do: a raw field outside :data:`RAW_FIELD_G` is said, and the units that fit
    are named. With a calibration the field is checked after applying it
    (:func:`ecompass.consistency.check_applied`), so only the accelerometer is checked here.

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction after the units and scale, g.
    mag : numpy.ndarray, shape (N, 3)
        Field after the units and scale, Gauss.
    accel_units, mag_units : str
        Units the sensors were read in.
    accel_scale : float
        Counts per accelerometer unit it was read with.
    source : str
        The file, for the messages.
    calibrated : bool
        Whether a calibration is applied to ``mag``.
    down_sizes, mag_sizes : ecompass.rows.RowSizes, optional
        The row norms of ``down`` and ``mag``, when the caller has them (the same result, from those).

    Returns
    -------
    warnings : list of str

    Raises
    ------
    ecompass.errors.UserError
        Where the accelerometer's units are wrong.
    """
    from .errors import UserError

    down_sizes, mag_sizes = RowSizes.of(down, down_sizes), RowSizes.of(mag, mag_sizes)
    if down_sizes.finite().size >= 10:
        why = accel_range_reason(float(down_sizes.median()), accel_units, accel_scale)
        if why:
            # The numbers of the magnetometer columns, as in the file: 1 g or 9.81 m/s^2 there means swapped columns.
            raw = float(mag_sizes.median()) / TO_GAUSS[MagUnits(mag_units)] if mag_sizes.finite().size else np.nan
            lo, hi = ACCEL_RANGE_G
            if lo <= raw <= hi or lo * STANDARD_GRAVITY <= raw <= hi * STANDARD_GRAVITY:
                why += (f"; the magnetometer columns read {raw:.4g} (median magnitude), as an accelerometer does: "
                        "are the accelerometer and magnetometer columns swapped?")
            raise UserError(f"{source}: {why}")
    if calibrated:
        return []
    if mag_sizes.finite(nonzero=True).size < 10:
        return []
    field_g = float(mag_sizes.median(nonzero=True))
    if RAW_FIELD_G[0] <= field_g <= RAW_FIELD_G[1]:
        return []
    return [f"{source}: {field_range_reason(field_g, mag_units)}; the heading's direction does not depend on the "
            "units, but every field strength said here does"]
