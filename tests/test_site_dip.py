"""A --location the data disagree with (the model's inclination more than 10 deg from the measured dip; a
southern site on northern data) is refused or said (ecompass.physical.site_dip_reason, hemisphere_warning)."""
from ecompass.cli import main

from broad_edits import broad as _broad, run_cli as _run, save as _save


def test_a_location_whose_inclination_the_data_disagree_with_is_refused(tmp_path, capsys):
    path = _save(tmp_path / "b.csv", _broad(slice(None, None, 4)))
    out = tmp_path / "h.csv"
    # Latitude and longitude swapped: the model's inclination there is +5 deg, the field dips 70.
    for extra in ([], ["--fusion", "off"]):
        rc, last = _run(capsys, "heading", path, "--location", "13.4,52.5", "--date", "2026-06-01", "-o", out, *extra)
        assert rc == 2 and not out.exists()
        assert "--location: the World Magnetic Model's inclination there is" in last
        assert "check the location (latitude first" in last
    # Berlin, where BROAD was recorded: 68 deg against 70.7 measured.
    rc, _ = _run(capsys, "heading", path, "--location", "52.5,13.4", "--date", "2026-06-01", "-o", out)
    assert rc == 0


def test_a_southern_location_on_northern_data_is_said_not_fitted_away(tmp_path, capsys):
    path = _save(tmp_path / "b.csv", _broad(slice(None, None, 4)))
    rc = main(["heading", path, "--location", "-33.9,151.2", "--date", "2026-06-01", "-o", str(tmp_path / "h.csv")])
    err = capsys.readouterr().err
    assert rc == 0
    warn = [x for x in err.splitlines() if x.startswith("warning: accel-convention: gravity")]
    assert len(warn) == 1 and "chosen only because the site's field points up" in warn[0]
    assert "the location is wrong" in warn[0] and "mirrored" in warn[0]


def test_calibrate_refuses_a_site_or_inclination_the_fit_dips_far_from(tmp_path, capsys):
    # The sign was detected to fit the prior's (field pointing up), the fit dipped -69 deg against -23 or
    # -20, and the calibration was written with exit 0: every heading with it mirrored, 142 deg RMS off.
    path = _save(tmp_path / "b.csv", _broad(slice(None, None, 4)))
    cal = tmp_path / "c.json"
    for extra, said in ((["--location", "0,-30", "--date", "2026-06-01"], "--location: the World Magnetic Model's"),
                        (["--inclination", "-20"], "detected to fit the sign of --inclination")):
        rc = main(["calibrate", path, *extra, "-o", str(cal)])
        err = capsys.readouterr().err
        assert rc == 2 and not cal.exists() and "Traceback" not in err
        assert "disagrees with the data" in err and said in err
    # Berlin, and a sign given with an --inclination far off (said, as before): written.
    for extra in (["--location", "52.5,13.4", "--date", "2026-06-01"],
                  ["--inclination", "20", "--accel-convention", "specific-force"]):
        rc, _ = _run(capsys, "calibrate", path, *extra, "-o", cal)
        assert rc == 0 and cal.exists()
        cal.unlink()
