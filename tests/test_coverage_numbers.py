"""One heading-coverage number (issue 8): inspect, the refusal and a 2-D report count it alike."""
import re

from conftest import shared
from ecompass.cli import main


def _degrees(pattern, text):
    return [int(x) for x in re.findall(pattern, text)]


def test_px4_heading_coverage_is_one_number_everywhere(capsys):
    ulg = shared("px4/sample.ulg")
    assert main(["inspect", ulg]) == 0
    out = capsys.readouterr().out
    (seen,) = _degrees(r"azimuth of the horizontal field (\d+) of 360 deg \(\d+ quasi-static", out)
    counted = re.search(r"azimuth of the horizontal field \d+ of 360 deg \((\d+) quasi-static samples", out).group(1)
    assert main(["calibrate", ulg]) == 2
    err = capsys.readouterr().err
    turned = _degrees(r"these data turn through (\d+) deg", err) + _degrees(r"turned through only (\d+) of 360", err)
    assert len(turned) == 2 and set(turned) == {seen}
    assert err.count(f"{counted} quasi-static samples") >= 2
    # The note's own method is not refused; its report gives the same raw number beside its own.
    assert main(["calibrate", ulg, "--model", "note-2d"]) == 0
    cap = capsys.readouterr()
    line = next(s for s in (cap.out + cap.err).splitlines() if "incomplete azimuth coverage" in s)
    assert f"{seen} deg raw" in line and f"{counted} quasi-static samples" in line
