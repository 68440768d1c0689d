"""`calibrate --location` (World Magnetic Model priors) and `--note-plot DIR` (the note's figures)."""
import json

import pytest

from conftest import shared
from ecompass.cli import main

BROAD01 = "broad/01_undisturbed_slow_rotation_A.csv"


def test_location_supplies_field_and_inclination_priors(tmp_path, capsys):
    pytest.importorskip("wmm")  # wmm-calculator (Python >= 3.11)
    from ecompass import wmm

    field, incl = wmm.priors_from_location("52.52,13.40", "2026-12-12")
    out = tmp_path / "cal.json"
    assert main(["calibrate", shared(BROAD01), "--accel-convention", "specific-force",
                 "--location", "52.52,13.40", "--date", "2026-12-12", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"field {field:.4f} G" in err and f"inclination {incl:+.2f} deg" in err
    cal = json.loads(out.read_text())
    # With a known field the matrix is scaled so that |m_cal| is that field.
    assert cal["field_strength"] == pytest.approx(field, rel=0.01)


def test_date_without_location_is_a_user_error(capsys):
    assert main(["calibrate", shared(BROAD01), "--date", "2026-01-01"]) == 2
    assert "--date is used with --location" in capsys.readouterr().err


def test_note_plot_writes_the_notes_figures(tmp_path):
    pytest.importorskip("matplotlib")
    csv = tmp_path / "level.csv"
    # A level turn with hard iron, in the note's own frame (z down, gravity sign).
    import numpy as np

    a = np.radians(np.arange(0, 720, 2.0))
    rows = ["ax,ay,az,mx,my,mz"] + [f"0,0,1,{0.25 * np.cos(x) + 0.05:.5f},{-0.2 * np.sin(x) - 0.03:.5f},0.4"
                                    for x in a]
    csv.write_text("\n".join(rows) + "\n")
    plots = tmp_path / "plots"
    assert main(["calibrate", str(csv), "--accel-convention", "gravity", "--model", "note-2d",
                 "--note-plot", str(plots)]) == 0
    files = sorted(p.name for p in plots.glob("*.png"))
    assert len(files) >= 11
    assert all((plots / f).stat().st_size > 1000 for f in files)


def test_selection_log_only_with_verbose(capsys):
    assert main(["calibrate", shared(BROAD01), "--accel-convention", "specific-force"]) == 0
    out = capsys.readouterr().out
    assert "selection:" not in out and "add --verbose" in out
    assert "residual:" in out and "coverage:" in out


@pytest.mark.parametrize("args,match", [
    (["--field", "-1"], "--field -1: give the field strength in Gauss; the Earth's is 0.22-0.67 G"),
    (["--field", "50"], "(50 reads as ut: --field 0.5)"),
    (["--inclination", "120"], "--inclination 120.0: give degrees in -90..90"),
])
def test_bad_priors_are_one_line_errors(args, match, capsys):
    assert main(["calibrate", shared(BROAD01), "--accel-convention", "specific-force", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert match in err[-1]


def test_detection_errors_name_the_file(tmp_path, capsys):
    p = tmp_path / "allnan.csv"
    p.write_text("ax,ay,az,mx,my,mz\nnan,nan,nan,nan,nan,nan\nnan,0,1,0.2,0,0.4\n")
    assert main(["calibrate", str(p)]) == 2
    assert f"{p}: accelerometer: no finite samples" in capsys.readouterr().err


def test_data_that_are_not_a_steady_field_are_refused(tmp_path, capsys):
    import numpy as np

    p = tmp_path / "noise.csv"
    rows = np.random.default_rng(0).normal(size=(200, 6))
    np.savetxt(p, rows, delimiter=",", header="ax,ay,az,mx,my,mz", comments="")
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(p), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "residual: the field magnitude still varies by" in err and "no calibration written" in err
    assert not out.exists()
