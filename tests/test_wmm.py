"""World Magnetic Model wrapper: NOAA's published test values, an independent
spherical-harmonic synthesis, parsing, warnings, and the CLI."""
from __future__ import annotations

import math
from datetime import date
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

wmm_pkg = pytest.importorskip("wmm", reason="wmm-calculator (the World Magnetic Model) is not installed")

from ecompass import wmm  # noqa: E402
from ecompass.cli import main  # noqa: E402
from ecompass.errors import UserError  # noqa: E402

# NOAA's published WMM2025 test values (WMM2025 report, test-value table):
# decimal year, height above the ellipsoid (km), lat, lon, declination, inclination (deg).
WMM2025_TEST_VALUES = [
    (2025.0, 0, 80, 0, 1.28, 83.21),
    (2025.0, 0, 0, 120, -0.16, -14.93),
    (2025.0, 0, -80, 240, 68.78, -72.00),
    (2025.0, 100, 80, 0, 0.85, None),
    (2025.0, 100, 0, 120, -0.15, None),
    (2025.0, 100, -80, 240, 68.21, None),
    (2027.5, 0, 80, 0, 2.59, None),
    (2027.5, 0, 0, 120, -0.24, None),
    (2027.5, 0, -80, 240, 68.49, None),
    (2027.5, 100, 80, 0, 2.16, None),
    (2027.5, 100, 0, 120, -0.23, None),
    (2027.5, 100, -80, 240, 67.93, None),
]
# The same table's X, Y, Z (nT) at 2025.0, height 0.
WMM2025_XYZ = {(80, 0): (6521.6, 145.9, 54791.5), (0, 120): (39677.8, -109.6, -10580.2),
               (-80, 240): (6117.5, 15751.9, -52022.5)}


@pytest.mark.parametrize("year,alt,lat,lon,dec,inc", WMM2025_TEST_VALUES)
def test_declination_matches_noaa_published_test_values(year, alt, lat, lon, dec, inc):
    info = wmm.field_at(lat, lon, alt, year)
    # The table is rounded to 0.01 deg.
    assert abs(info.declination_deg - dec) <= 0.0051
    if inc is not None:
        assert abs(info.inclination_deg - inc) <= 0.0051
    assert info.warnings == []


@pytest.mark.parametrize("lat,lon", list(WMM2025_XYZ))
def test_components_match_noaa_published_test_values(lat, lon):
    info = wmm.field_at(lat, lon, 0.0, 2025.0)
    x, y, z = WMM2025_XYZ[(lat, lon)]
    assert info.north_gauss * 1e5 == pytest.approx(x, abs=0.051)
    assert info.east_gauss * 1e5 == pytest.approx(y, abs=0.051)
    assert info.vertical_gauss * 1e5 == pytest.approx(z, abs=0.051)
    assert info.intensity_gauss == pytest.approx(math.sqrt(x * x + y * y + z * z) * 1e-5, rel=1e-5)
    assert info.horizontal == info.horizontal_gauss and info.vertical == info.vertical_gauss


# ------------------------------------------------------------- independent synthesis

def _coefficients():
    """g, h, g_dot, h_dot (nT, nT/yr) and the epoch from the package's WMM.COF."""
    path = Path(wmm_pkg.__file__).parent / "coefs" / "WMM.COF"
    lines = path.read_text().splitlines()
    epoch = float(lines[0].split()[0])
    g, h, gd, hd = (np.zeros((13, 13)) for _ in range(4))
    for line in lines[1:]:
        f = line.split()
        if len(f) < 6 or f[0].startswith("9999"):
            break
        n, m = int(f[0]), int(f[1])
        g[n, m], h[n, m], gd[n, m], hd[n, m] = (float(v) for v in f[2:6])
    return epoch, g, h, gd, hd


def _synthesis(lat, lon, alt_km, year):
    """Geodetic north, east, down field (nT), written from the WMM report's equations.

    Schmidt semi-normalised spherical harmonics to degree 12, linear secular
    variation, WGS-84 geodetic to geocentric conversion and back.
    """
    epoch, g0, h0, gd, hd = _coefficients()
    g, h = g0 + gd * (year - epoch), h0 + hd * (year - epoch)
    a_wgs, f = 6378.137, 1 / 298.257223563
    e2 = f * (2 - f)
    phi, lam = math.radians(lat), math.radians(lon)
    rc = a_wgs / math.sqrt(1 - e2 * math.sin(phi) ** 2)
    p = (rc + alt_km) * math.cos(phi)
    zz = (rc * (1 - e2) + alt_km) * math.sin(phi)
    r = math.hypot(p, zz)
    phic = math.asin(zz / r)
    x, s = math.sin(phic), math.cos(phic)       # cos and sin of the colatitude
    pnm = np.zeros((14, 14))
    for m in range(13):
        pnm[m, m] = math.prod(range(1, 2 * m, 2)) * s ** m
        if m + 1 <= 12:
            pnm[m + 1, m] = x * (2 * m + 1) * pnm[m, m]
        for n in range(m + 2, 13):
            pnm[n, m] = ((2 * n - 1) * x * pnm[n - 1, m] - (n + m - 1) * pnm[n - 2, m]) / (n - m)
    br = bt = bp = 0.0
    a = 6371.2
    for n in range(1, 13):
        k = (a / r) ** (n + 2)
        for m in range(n + 1):
            norm = math.sqrt((2 - (m == 0)) * math.factorial(n - m) / math.factorial(n + m))
            pn, pn1 = norm * pnm[n, m], norm * pnm[n - 1, m]
            dp = (n * x * pn - (n + m) * pn1) / s        # dP/dtheta
            c, sn = math.cos(m * lam), math.sin(m * lam)
            br += (n + 1) * k * (g[n, m] * c + h[n, m] * sn) * pn
            bt -= k * (g[n, m] * c + h[n, m] * sn) * dp
            bp -= k * m * (-g[n, m] * sn + h[n, m] * c) * pn / s
    xc, yc, zc = -bt, bp, -br
    psi = phic - phi
    return xc * math.cos(psi) - zc * math.sin(psi), yc, xc * math.sin(psi) + zc * math.cos(psi)


@settings(max_examples=25, deadline=None)
@given(lat=st.floats(-85, 85), lon=st.floats(-180, 179.9), alt=st.floats(0, 10),
       year=st.floats(2025.0, 2029.9))
def test_field_matches_an_independent_spherical_harmonic_synthesis(lat, lon, alt, year):
    info = wmm.field_at(lat, lon, alt, year)
    x, y, z = _synthesis(lat, lon, alt, year)
    assert info.north_gauss * 1e5 == pytest.approx(x, abs=1e-3)
    assert info.east_gauss * 1e5 == pytest.approx(y, abs=1e-3)
    assert info.vertical_gauss * 1e5 == pytest.approx(z, abs=1e-3)
    assert info.declination_deg == pytest.approx(math.degrees(math.atan2(y, x)), abs=1e-5)


@pytest.mark.parametrize("when", ["2031-06-01", "2023-03-01"])
def test_outside_the_validity_dates_the_model_is_extrapolated_and_warns(when):
    info = wmm.field_at(52.2, 0.12, 0.0, when)
    year = wmm.decimal_year(date.fromisoformat(when))
    x, y, z = _synthesis(52.2, 0.12, 0.0, year)     # the model's linear-in-time formula
    assert info.north_gauss * 1e5 == pytest.approx(x, abs=1e-2)
    assert info.vertical_gauss * 1e5 == pytest.approx(z, abs=1e-2)
    assert len(info.warnings) == 1
    assert "validity" in info.warnings[0] and "extrapolated" in info.warnings[0]
    assert ("after" if when > "2030" else "before") in info.warnings[0]


def test_the_validity_warning_starts_on_the_models_first_invalid_day(capsys):
    # WMM-2025: valid 2024-11-13 to 2029-12-31 (decimal years 2024.866 <= y < 2030.0).
    name, first, end, first_s, last_s = wmm.validity()
    assert (first_s, last_s, end) == ("2024-11-13", "2029-12-31", 2030.0)
    assert wmm.field_at(52.2, 0.12, 0.0, "2029-12-31").warnings == []
    assert wmm.field_at(52.2, 0.12, 0.0, "2024-11-13").warnings == []
    after = wmm.field_at(52.2, 0.12, 0.0, "2030-01-01").warnings
    before = wmm.field_at(52.2, 0.12, 0.0, "2024-11-12").warnings
    assert len(after) == 1 and after[0].startswith("2030-01-01 is 1 day after the validity of WMM-2025")
    assert len(before) == 1 and before[0].startswith("2024-11-12 is 1 day before the validity of WMM-2025")
    assert "2 days after" in wmm.field_at(52.2, 0.12, 0.0, "2030-01-02").warnings[0]
    # The last day the code extrapolates to warns; the day after is refused, as before.
    assert "10.0 years after" in wmm.field_at(52.2, 0.12, 0.0, "2040-01-01").warnings[0]
    with pytest.raises(UserError, match="more than 10 years"):
        wmm.field_at(52.2, 0.12, 0.0, "2040-01-02")
    assert main(["field", "52,0", "--date", "2030-01-01"]) == 0
    assert "warning:" in capsys.readouterr().err


def test_blackout_zone_and_altitude_warnings():
    # Near the north magnetic pole the horizontal field is a few hundred nT.
    assert any("blackout" in w for w in wmm.field_at(86.5, 160.0, 0.0, "2026-01-01").warnings)
    assert any("altitude" in w for w in wmm.field_at(10.0, 10.0, 2500.0, "2026-01-01").warnings)
    assert wmm.field_at(48.1, 11.6, 0.5, "2026-01-01").warnings == []


def test_priors_from_location():
    fs, inc = wmm.priors_from_location("-33.86,151.21", "2026-03-01")
    info = wmm.field_at(-33.86, 151.21, 0.0, "2026-03-01")
    assert (fs, inc) == pytest.approx((info.intensity_gauss, info.inclination_deg), rel=1e-12)
    assert 0.25 < fs < 0.65 and inc < -50           # southern hemisphere: field points up
    fs_n, inc_n = wmm.priors_from_location("52.2,0.12,0.03", "2026-03-01")
    assert inc_n > 60


# ------------------------------------------------------------- parsing


@pytest.mark.parametrize("text,expect", [
    ("52.2,0.12", (52.2, 0.12, 0.0)),
    (" -33.86 , 151.21 , 0.05 ", (-33.86, 151.21, 0.05)),
    ("-80,240", (-80.0, -120.0, 0.0)),
    ("0,-180", (0.0, -180.0, 0.0)),
])
def test_parse_location(text, expect):
    assert wmm.parse_location(text) == pytest.approx(expect)


@pytest.mark.parametrize("text,words", [
    ("52.2", "LAT,LON"), ("a,b", "numbers"), ("91,0", "latitude"), ("0,400", "longitude"),
    ("1,2,3,4", "LAT,LON"), ("nan,0", "finite"), ("10,10,30000", "kilometres"), ("52,", "LAT,LON"),
])
def test_parse_location_rejects_bad_input(text, words):
    with pytest.raises(UserError, match=words):
        wmm.parse_location(text)


def test_parse_date():
    assert wmm.parse_date("2026-03-01") == date(2026, 3, 1)
    assert isinstance(wmm.parse_date(None), date)
    for bad in ("2026-02-30", "01/03/2026", "2026"):
        with pytest.raises(UserError, match="--date"):
            wmm.parse_date(bad)


def test_true_heading_adds_declination_and_wraps():
    assert wmm.true_heading_deg(350.0, 15.0) == pytest.approx(5.0)
    assert wmm.true_heading_deg(5.0, -15.0) == pytest.approx(350.0)
    h = wmm.true_heading_deg(np.array([0.0, np.nan, 359.0]), -1e-15)
    assert np.isnan(h[1]) and 0 <= h[0] < 360 and h[2] == pytest.approx(359.0)


@given(h=st.floats(0, 360, exclude_max=True), d=st.floats(-180, 180))
def test_true_heading_range_and_offset(h, d):
    t = wmm.true_heading_deg(h, d)
    assert 0.0 <= t < 360.0
    diff = (t - h - d) % 360.0
    assert min(diff, 360.0 - diff) < 1e-9


# ------------------------------------------------------------- CLI


def test_field_command(capsys):
    assert main(["field", "-33.86,151.21,0.05", "--date", "2026-03-01"]) == 0
    out = capsys.readouterr().out
    info = wmm.field_at(-33.86, 151.21, 0.05, "2026-03-01")
    assert f"declination: {info.declination_deg:+.2f} deg (east)" in out
    assert "33.8600 S" in out and "(up)" in out


def test_field_command_json_and_warning(capsys):
    import json

    assert main(["field", "52,0", "--date", "2032-01-01", "--json"]) == 0
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["date"] == "2032-01-01" and d["warnings"]
    assert "warning:" in cap.err and "validity" in cap.err


@pytest.mark.parametrize("args", [["field", "95,0"], ["field", "52,0", "--date", "2026-13-01"]])
def test_field_command_user_errors_are_one_line(args, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ecompass field: error:")


def _southern_csv(path, n=400, seed=3):
    """Specific-force data recorded where the field points up (inclination -60 deg)."""
    from synth import attitudes, body_samples, true_heading_deg

    rot = attitudes(n, seed=seed, max_tilt_deg=30)
    down, mag = body_samples(rot, field_g=0.55, inclination_deg=-60.0)
    acc = -down
    t = np.arange(n) * 0.01
    np.savetxt(path, np.column_stack([t, acc, mag]), delimiter=",", header="t,ax,ay,az,mx,my,mz", comments="")
    return true_heading_deg(rot)


def _circ(a, b):
    d = np.abs((np.asarray(a) - np.asarray(b)) % 360.0)
    return np.minimum(d, 360.0 - d)


def test_heading_location_adds_true_heading_and_resolves_the_southern_sign(tmp_path, capsys):
    data = tmp_path / "south.csv"
    truth = _southern_csv(data)
    out_plain, out_loc = tmp_path / "plain.csv", tmp_path / "loc.csv"
    # Without a location, 'auto' assumes the field dips down: the sign comes out wrong.
    assert main(["heading", str(data), "--accel-convention", "auto", "-o", str(out_plain)]) == 0
    plain = np.genfromtxt(out_plain, delimiter=",", names=True)
    assert np.median(_circ(plain["heading_deg"], truth)) > 20
    assert main(["heading", str(data), "--accel-convention", "auto", "--location", "-33.86,151.21",
                 "--date", "2026-03-01", "-o", str(out_loc)]) == 0
    err = capsys.readouterr().err
    assert "declination" in err and "expected inclination -64" in err
    h = np.genfromtxt(out_loc, delimiter=",", names=True)
    assert np.max(_circ(h["heading_deg"], truth)) < 1e-3                           # 4 decimals in the CSV
    decl = wmm.field_at(-33.86, 151.21, 0.0, "2026-03-01").declination_deg
    assert np.max(_circ(h["true_heading_deg"], h["heading_deg"] + decl)) < 1e-3   # CSV keeps 4 decimals
    assert "true_heading_deg" not in plain.dtype.names


def test_heading_date_without_location_is_a_user_error(tmp_path, capsys):
    data = tmp_path / "south.csv"
    _southern_csv(data, n=20)
    assert main(["heading", str(data), "--date", "2026-03-01"]) == 2
    assert "--location" in capsys.readouterr().err


def test_wmm_missing_is_a_user_error(monkeypatch):
    import builtins

    real = builtins.__import__

    def fake(name, *a, **k):
        if name == "wmm":
            raise ImportError("no wmm")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(UserError, match="ecompass\\[wmm\\]"):
        wmm.field_at(0.0, 0.0)

