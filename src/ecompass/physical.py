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

import numpy as np

from .conventions import STANDARD_GRAVITY, TO_GAUSS, MagUnits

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
#: The Earth's field strength at the surface, Gauss (World Magnetic Model extremes, rounded out).
EARTH_FIELD_G = (0.22, 0.67)
#: A typical mid-latitude field, Gauss, for a first guess at a raw magnetometer's scale.
TYPICAL_FIELD_G = 0.5
#: Warn when the fitted field differs from the World Magnetic Model's by more than this factor.
WMM_RATIO_WARN = 1.15
#: Median |a| (g) of any recording of a sensor that is not in free fall or a centrifuge.
ACCEL_RANGE_G = (0.8, 1.25)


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
    hint = (f"for raw integer readings give --accel-units g --accel-scale {raw:.5g} (counts per g)"
            if raw > 20 else "check --accel-units and --accel-scale")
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
    ang = details.get("alignment_deg", details.get("alignment_tested_deg"))
    if ang is not None and np.isfinite(ang) and ang > MAX_ALIGNMENT_DEG:
        out.append(f"the magnetometer-to-accelerometer rotation is {ang:.1f} deg; chips on a board or a "
                   f"mounted module are aligned within {MAX_ALIGNMENT_DEG:.0f} deg, so this is an axis-map or "
                   f"sign error, not a misalignment; {fix}")
    return out
