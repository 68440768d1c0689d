"""The Earth's field at a place and date, from NOAA's World Magnetic Model.

A thin wrapper over NOAA's ``wmm-calculator`` package (module ``wmm``, which
depends on ``geomaglib``). It converts the model's nT to Gauss, names the
angles the way the rest of ecompass uses them, and turns the model's
limits (validity dates, blackout zone near the magnetic poles, altitude
range) into warnings in plain words.

Conventions: declination is positive east (true heading = magnetic heading
+ declination); inclination and the vertical component are positive
*down* (northern hemisphere positive). Altitude is height above the WGS-84
ellipsoid (what GPS reports), kilometres.

Outside the model's validity dates the field is extrapolated with the
model's own secular variation. The WMM is linear in time, so this is exactly
the model's formula evaluated beyond its dates; only its accuracy is not
guaranteed, and the warning says so.
"""
from __future__ import annotations

import calendar
import math
import re
import warnings as _warnings
from dataclasses import dataclass, field
from datetime import date as _date
from datetime import datetime, timezone

import numpy as np

from .errors import UserError

NT_PER_GAUSS = 1e5
#: Horizontal intensity (nT) below which NOAA's military specification calls
#: the area a blackout zone (compass unusable) and a caution zone.
BLACKOUT_NT = 2000.0
CAUTION_NT = 6000.0
#: Altitudes (km) over which the WMM meets its specification.
ALT_RANGE_KM = (-1.0, 1900.0)
#: Years beyond the validity dates that secular variation may still be extrapolated (refused past that).
MAX_EXTRAPOLATION_YEARS = 10.0

_EXAMPLE = "for example 52.2,0.12 or -33.86,151.21,0.05"


@dataclass
class FieldInfo:
    """The model field at one place and date.

    Attributes
    ----------
    declination_deg : float
        Angle from true north to magnetic north, degrees, east positive.
    inclination_deg : float
        Dip below the horizontal, degrees, down positive.
    intensity_gauss : float
        Total field ``|B|``, Gauss.
    horizontal_gauss : float
        Horizontal intensity, Gauss.
    vertical_gauss : float
        Vertical component, Gauss, down positive.
    north_gauss, east_gauss : float
        Horizontal components towards true north and east, Gauss.
    date : datetime.date
        Date evaluated.
    decimal_year : float
    lat_deg, lon_deg, alt_km : float
        Geodetic latitude and longitude (degrees), height above the WGS-84
        ellipsoid (km).
    model : str
        Model name and validity, for example ``"WMM-2025 (valid 2024-11-13 to 2029-12-31)"``.
    warnings : list of str
        One plain sentence per limit that applies (dates, blackout zone,
        altitude); empty when the model is used within its specification.
    """

    declination_deg: float
    inclination_deg: float
    intensity_gauss: float
    horizontal_gauss: float
    vertical_gauss: float
    north_gauss: float
    east_gauss: float
    date: _date
    decimal_year: float
    lat_deg: float
    lon_deg: float
    alt_km: float
    model: str
    warnings: list = field(default_factory=list)

    @property
    def horizontal(self) -> float:
        """Horizontal intensity, Gauss (alias of ``horizontal_gauss``)."""
        return self.horizontal_gauss

    @property
    def vertical(self) -> float:
        """Vertical component, Gauss, down positive (alias of ``vertical_gauss``)."""
        return self.vertical_gauss


# ---------------------------------------------------------------- parsing


def parse_location(text: str, what: str = "--location") -> tuple[float, float, float]:
    """Parse ``"LAT,LON[,ALT_KM]"``.

    Parameters
    ----------
    text : str
        Latitude and longitude in degrees (north and east positive), and an
        optional height above the WGS-84 ellipsoid in km.
    what : str
        Option name used in error messages.

    Returns
    -------
    (lat_deg, lon_deg, alt_km) : tuple of float
        Longitude is returned in [-180, 180).
    """
    parts = [p.strip() for p in str(text).split(",")]
    if len(parts) not in (2, 3) or any(p == "" for p in parts):
        raise UserError(f"{what} {text!r}: give LAT,LON[,ALT_KM] in degrees and km, {_EXAMPLE}")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise UserError(f"{what} {text!r}: LAT, LON and ALT_KM must be numbers, {_EXAMPLE}") from None
    if not all(math.isfinite(v) for v in vals):
        raise UserError(f"{what} {text!r}: LAT, LON and ALT_KM must be finite numbers, {_EXAMPLE}")
    lat, lon = vals[0], vals[1]
    alt = vals[2] if len(vals) == 3 else 0.0
    if not -90.0 <= lat <= 90.0:
        raise UserError(f"{what} {text!r}: latitude {lat:g} is outside -90..90 (latitude comes first, {_EXAMPLE})")
    if not -180.0 <= lon <= 360.0:
        raise UserError(f"{what} {text!r}: longitude {lon:g} is outside -180..360")
    if not -100.0 <= alt <= 10000.0:
        raise UserError(f"{what} {text!r}: altitude {alt:g} km is not plausible; ALT_KM is in kilometres "
                        "(0.1 for 100 m)")
    lon = (lon + 180.0) % 360.0 - 180.0
    return lat, lon, alt


def parse_date(text: str | None, what: str = "--date") -> _date:
    """Parse ``YYYY-MM-DD`` (``None`` or ``""`` = today, UTC).

    Parameters
    ----------
    text : str or None
        ISO date.

    Returns
    -------
    datetime.date
    """
    if text is None or str(text).strip() == "":
        return datetime.now(timezone.utc).date()
    s = str(text).strip()
    if not re.fullmatch(r"\d{4}-\d{1,2}-\d{1,2}", s):
        raise UserError(f"{what} {text!r}: give the date as YYYY-MM-DD, for example 2026-03-01")
    try:
        y, m, d = (int(x) for x in s.split("-"))
        return _date(y, m, d)
    except ValueError as e:
        raise UserError(f"{what} {text!r}: not a valid date ({e})") from None


def _days_in_year(year: int) -> int:
    # Not date(year + 1, 1, 1) - date(year, 1, 1): that fails for the last year datetime knows, 9999.
    return 366 if calendar.isleap(year) else 365


def decimal_year(d: _date) -> float:
    """Calendar date as a decimal year (day start), the way the WMM counts it."""
    start = _date(d.year, 1, 1)
    return d.year + (d - start).days / _days_in_year(d.year)


def _date_from_decimal(y: float, what: str = "date") -> _date:
    if not (math.isfinite(y) and _date.min.year <= y < _date.max.year + 1):
        raise UserError(f"{what} {y!r}: give a year between {_date.min.year} and {_date.max.year}")
    year = int(math.floor(y))
    start = _date(year, 1, 1)
    days = min(int(round((y - year) * _days_in_year(year))), _days_in_year(year) - 1)
    return _date.fromordinal(start.toordinal() + days)


# ---------------------------------------------------------------- the model


def _model():
    try:
        from wmm import wmm_calc
    except ImportError:
        raise UserError("the World Magnetic Model is not installed; install it with "
                        "pip install 'ecompass[wmm]' (package wmm-calculator)") from None
    return wmm_calc()


def _evaluate(lat, lon, alt, dyear):
    """Model X, Y, Z (nT) and their secular variation (nT/yr) at one point."""
    m = _model()
    with _warnings.catch_warnings():
        # The package warns (with terminal colour codes) about the blackout
        # zone and altitude; ecompass words those limits itself.
        _warnings.simplefilter("ignore")
        m.setup_time(dyear=dyear)
        m.setup_env(lat, lon, alt)
        x, y, z = (float(np.ravel(v)[0]) for v in m.forward_base())
        dx, dy, dz = (float(np.ravel(v)[0]) for v in m.forward_sv())
    return (x, y, z), (dx, dy, dz)


def validity() -> tuple[str, float, float, str, str]:
    """The installed model's name and validity.

    Returns
    -------
    (name, first_year, end_year, first_date, last_date)
        ``first_year`` <= valid decimal year < ``end_year``; the dates are ISO
        strings of the first and last valid day.
    """
    m = _model()
    coefs = m.load_coeffs()
    first = float(np.ravel(coefs["min_year"])[0])
    end = float(coefs["epoch"]) + 5.0
    name = str(coefs.get("model_name", "WMM"))
    last_day = _date.fromordinal(_date_from_decimal(end).toordinal() - 1)
    return name, first, end, _date_from_decimal(first).isoformat(), last_day.isoformat()


def field_at(lat: float, lon: float, alt_km: float = 0.0, date: _date | float | str | None = None) -> FieldInfo:
    """The model field at a place and date.

    Parameters
    ----------
    lat, lon : float
        Geodetic latitude and longitude, degrees (north, east positive).
    alt_km : float
        Height above the WGS-84 ellipsoid, km.
    date : datetime.date, float, str or None
        A date, a decimal year, an ISO ``YYYY-MM-DD`` string, or ``None``
        for today (UTC).

    Returns
    -------
    FieldInfo
        Outside the validity dates the field is the model extrapolated with
        its secular variation, and ``warnings`` says by how much.
    """
    if isinstance(date, str) or date is None:
        date = parse_date(date)
    if isinstance(date, datetime):
        date = date.date()
    if isinstance(date, _date):
        dyear = decimal_year(date)
    else:
        dyear = float(date)
        date = _date_from_decimal(dyear)
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 360.0 and math.isfinite(alt_km)):
        raise UserError(f"location {lat},{lon},{alt_km}: latitude must be in -90..90, longitude in -180..360")
    name, first, end, first_s, last_s = validity()
    model_desc = f"{name} (valid {first_s} to {last_s})"
    if not first - MAX_EXTRAPOLATION_YEARS <= dyear <= end + MAX_EXTRAPOLATION_YEARS:
        raise UserError(
            f"--date {date.isoformat()}: {name} is valid from {first_s} to {last_s}, and its secular variation "
            f"cannot be extrapolated more than {MAX_EXTRAPOLATION_YEARS:g} years beyond that (the field drifts "
            "by degrees per decade); give the date of the recording")
    notes = []
    # Evaluate inside the dates and extrapolate linearly: the WMM's
    # coefficients are linear in time, so this *is* the model's formula.
    edge = min(max(dyear, first), end - 1e-6)
    (x, y, z), (dx, dy, dz) = _evaluate(lat, lon, alt_km, edge)
    years = dyear - edge
    x, y, z = x + dx * years, y + dy * years, z + dz * years
    # Valid means first <= dyear < end (validity()); the 1e-6 step back from
    # `end` must not hide the first invalid day, so the test is on the dates.
    if dyear < first or dyear >= end:
        side = "after" if dyear >= end else "before"
        days = (date - _date.fromisoformat(last_s)).days if dyear >= end \
            else (_date.fromisoformat(first_s) - date).days
        span = f"{days} day{'s' if days != 1 else ''}" if days < 366 else f"{abs(years):.1f} years"
        notes.append(
            f"{date.isoformat()} is {span} {side} the validity of {name} "
            f"({first_s} to {last_s}); the field was extrapolated with the model's secular variation and "
            "its error grows with every year (typically 0.1 deg of declination per year or more); "
            + ("install a newer wmm-calculator when NOAA releases the next model"
               if years > 0 else "a historical model (IGRF) is more accurate for past dates"))
    h = math.hypot(x, y)
    f = math.sqrt(h * h + z * z)
    dec = math.degrees(math.atan2(y, x))
    inc = math.degrees(math.atan2(z, h))
    if h <= BLACKOUT_NT:
        notes.append(f"horizontal field {h:.0f} nT is in the WMM blackout zone around the magnetic pole "
                     f"(below {BLACKOUT_NT:.0f} nT): a magnetic compass is unreliable here")
    elif h <= CAUTION_NT:
        notes.append(f"horizontal field {h:.0f} nT is approaching the WMM blackout zone around the magnetic pole "
                     f"(below {CAUTION_NT:.0f} nT): compass accuracy is degraded here")
    if not ALT_RANGE_KM[0] <= alt_km <= ALT_RANGE_KM[1]:
        notes.append(f"altitude {alt_km:g} km is outside {ALT_RANGE_KM[0]:g}..{ALT_RANGE_KM[1]:g} km, "
                     "where the WMM meets its specification")
    return FieldInfo(declination_deg=dec, inclination_deg=inc, intensity_gauss=f / NT_PER_GAUSS,
                     horizontal_gauss=h / NT_PER_GAUSS, vertical_gauss=z / NT_PER_GAUSS,
                     north_gauss=x / NT_PER_GAUSS, east_gauss=y / NT_PER_GAUSS,
                     date=date, decimal_year=dyear, lat_deg=float(lat), lon_deg=float(lon),
                     alt_km=float(alt_km), model=model_desc,
                     warnings=notes)


def field_at_location(text: str, date: _date | float | str | None = None, what: str = "--location") -> FieldInfo:
    """:func:`field_at` for a ``"LAT,LON[,ALT_KM]"`` string (a CLI option value)."""
    lat, lon, alt = parse_location(text, what)
    return field_at(lat, lon, alt, date)


def priors_from_location(text: str, date: _date | float | str | None = None) -> tuple[float, float]:
    """Expected field strength and inclination for ``calibrate``.

    Parameters
    ----------
    text : str
        ``"LAT,LON[,ALT_KM]"`` (degrees, km).
    date : datetime.date, float, str or None
        As for :func:`field_at`; ``None`` is today.

    Returns
    -------
    (field_gauss, inclination_deg) : tuple of float
        Total intensity in Gauss and inclination in degrees (down positive,
        negative in the southern magnetic hemisphere), ready for
        ``--field`` and ``--inclination``.
    """
    info = field_at_location(text, date)
    return info.intensity_gauss, info.inclination_deg


def true_heading_deg(mag_heading_deg, declination_deg):
    """True heading from magnetic heading: ``heading + declination``, wrapped to [0, 360).

    Parameters
    ----------
    mag_heading_deg : float or numpy.ndarray
        Magnetic heading, degrees clockwise from magnetic north.
    declination_deg : float or numpy.ndarray
        Declination, degrees, east positive.

    Returns
    -------
    float or numpy.ndarray
        Degrees clockwise from true north in [0, 360); NaN stays NaN.
    """
    h = np.mod(np.asarray(mag_heading_deg, float) + np.asarray(declination_deg, float), 360.0)
    h = np.where(h >= 360.0, h - 360.0, h)  # -tiny mod 360 rounds to 360.0
    return float(h) if np.ndim(h) == 0 else h


def describe(info: FieldInfo) -> str:
    """Human-readable lines for ``ecompass field``."""
    ns = "N" if info.lat_deg >= 0 else "S"
    ew = "E" if info.lon_deg >= 0 else "W"
    dec_dir = "east" if info.declination_deg >= 0 else "west"
    inc_dir = "down" if info.inclination_deg >= 0 else "up"
    lines = [
        f"location: {abs(info.lat_deg):.4f} {ns}, {abs(info.lon_deg):.4f} {ew}, "
        f"{info.alt_km:g} km above the WGS-84 ellipsoid",
        f"date: {info.date.isoformat()} (decimal year {info.decimal_year:.3f})",
        f"model: {info.model}",
        f"declination: {info.declination_deg:+.2f} deg ({dec_dir}); "
        "true heading = magnetic heading + declination",
        f"inclination: {info.inclination_deg:+.2f} deg ({inc_dir})",
        f"intensity: {info.intensity_gauss:.4f} G = {info.intensity_gauss * 100:.2f} uT = "
        f"{info.intensity_gauss * NT_PER_GAUSS:.0f} nT",
        f"horizontal: {info.horizontal_gauss:.4f} G; vertical: {info.vertical_gauss:+.4f} G (down positive)",
    ]
    return "\n".join(lines) + "\n"
