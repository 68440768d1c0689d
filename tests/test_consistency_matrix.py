"""The consistency matrix (issue 8, section 4): every calibration applied to every copy is right or refused.

Each real recording is written as copies that a user could hold of the same motion: as it is,
in another unit (uT), with the magnetometer in another chip's axes (ICM-20948: x,-y,-z), with
the accelerometer's sign flipped (gravity convention), and as raw integer counts (given with
--accel-scale/--mag-scale). Each copy is calibrated with no convention flags (except the scales
of the raw copy, which no tool could guess), and each calibration is applied to every copy. A
pair passes when ``heading COPY --cal CAL`` either refuses (exit 2, one line, no output) or
gives the headings of ``heading COPY --cal COPY's own calibration`` within the tolerance below.
"""
import numpy as np
import pytest

from conftest import shared
from ecompass import io
from ecompass.cli import main

#: Largest RMS difference (degrees) between a cross-applied and the direct calibration's headings
#: that counts as "the same result": both are fits of the same motion, each with its own noise.
TOLERANCE_DEG = {"broad": 2.0, "ros": 3.0}
SOURCES = {"broad": ("broad/01_undisturbed_slow_rotation_A.csv", 8), "ros": ("ros1/phidgets_upside_down.csv", 1)}
ICM = np.diag([1.0, -1.0, -1.0])


def _copies(rec):
    """name -> (accel, mag, extra calibrate/heading flags) for one recording."""
    return {
        "gauss": (rec.accel, rec.mag, []),
        "ut": (rec.accel, rec.mag * 100.0, []),
        "icm-axes": (rec.accel, rec.mag @ ICM.T, []),
        "gravity-sign": (-rec.accel, rec.mag, []),
        "raw-counts": (np.round(rec.accel * 16384.0), np.round(rec.mag * 100.0 * 6.6667),
                       ["--accel-units", "g", "--accel-scale", "16384", "--mag-units", "ut",
                        "--mag-scale", "6.6667"]),
    }


@pytest.fixture(scope="module", params=sorted(SOURCES))
def matrix(request, tmp_path_factory):
    name = request.param
    rel, step = SOURCES[name]
    rec = io.read(shared(rel))
    rows = slice(None, None, step)
    d = tmp_path_factory.mktemp(name)
    copies = {}
    for cname, (acc, mag, flags) in _copies(rec.subset(rows)).items():
        path = d / f"{cname}.csv"
        np.savetxt(path, np.column_stack([rec.t[rows], acc, mag]), delimiter=",",
                   header="t,ax,ay,az,mx,my,mz", comments="", fmt="%.9g")
        cal = d / f"{cname}.json"
        rc = main(["calibrate", str(path), *flags, "-o", str(cal)])
        copies[cname] = (str(path), str(cal) if rc == 0 else None, flags)
    return name, d, copies


def _heading(path, cal, flags, out):
    rc = main(["heading", path, "--cal", cal, *flags, "-o", str(out)])
    if rc != 0:
        return None
    return np.genfromtxt(out, delimiter=",", names=True)["heading_deg"]


def _expected_deg(cal):
    import json

    with open(cal) as f:
        return float(json.load(f)["quality"]["expected_heading_error_deg"]["level"])


def _rms(a, b):
    d = (a - b + 180.0) % 360.0 - 180.0
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d ** 2)))


def test_every_calibration_on_every_copy_is_right_or_refused(matrix, capsys):
    name, d, copies = matrix
    calibrated = [c for c, (_, cal, _) in copies.items() if cal]
    # Every copy holds the same motion in conventions calibrate resolves: all must calibrate.
    assert calibrated == list(copies), f"{name}: not calibrated: {set(copies) - set(calibrated)}"
    table = []
    for data_name, (path, own_cal, flags) in copies.items():
        # The raw copy's flags are conventions of the file (its scales), given at heading time too.
        direct = _heading(path, own_cal, flags, d / f"direct_{data_name}.csv")
        assert direct is not None and np.isfinite(direct).mean() > 0.99
        for cal_name, (_, cal, _) in copies.items():
            out = d / f"{data_name}__{cal_name}.csv"
            capsys.readouterr()
            h = _heading(path, cal, flags, out)
            err = capsys.readouterr().err
            if h is None:
                assert "Traceback" not in err and not out.exists(), (data_name, cal_name, err)
                table.append((data_name, cal_name, "refused"))
                continue
            rms = _rms(h, direct)
            table.append((data_name, cal_name, f"{rms:.2f} deg"))
            # Two fits of the same motion agree within what their reports say (where the data leave the
            # model choice open, the runner-up's difference is part of the expected error).
            limit = max(TOLERANCE_DEG[name], _expected_deg(own_cal), _expected_deg(cal))
            assert rms < limit, (
                f"{name}: calibration of the {cal_name} copy on the {data_name} copy: {rms:.2f} deg RMS from "
                f"the direct result, and not refused; table so far: {table}")
    print(f"\n{name} matrix (data, calibration, RMS against direct):", *table, sep="\n  ")
