"""``calibrate --field`` that the data contradict is said, as the World Magnetic Model's field is (never
scaled away without a word)."""
import json
from importlib import resources

import pytest

from ecompass.cli import main

DEMO = str(resources.files("ecompass").joinpath("data/broad_01_demo.csv"))


@pytest.mark.parametrize("field,warned", [(0.25, True), (0.45, False), (0.60, True)])
def test_a_given_field_far_from_the_data_is_a_warning(tmp_path, capsys, field, warned):
    out = tmp_path / "cal.json"
    assert main(["calibrate", DEMO, "--field", str(field), "-o", str(out)]) == 0
    text = capsys.readouterr().out
    cal = json.loads(out.read_text())
    codes = [r["code"] for r in cal["quality"]["reasons"]]
    assert ("field-given" in codes) == warned
    assert (f"times the --field {field:.4f} G given" in text) == warned
    # The demo measures 0.433 G: the ratio is recorded either way.
    assert cal["quality"]["field_ratio_given"] == pytest.approx(0.433 / field, rel=0.01)
    assert cal["field_strength"] == pytest.approx(field, rel=1e-3)     # M is scaled to it


def test_an_inclination_the_data_contradict_is_named_as_the_reason(tmp_path, capsys):
    # Before, the fit held to --inclination 20 needed a 36 deg magnetometer rotation and was refused as
    # "an axis-map or sign error": the wrong cause. The demo's field dips about 69 deg.
    out = tmp_path / "cal.json"
    assert main(["calibrate", DEMO, "--inclination", "20", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the inclination given disagrees with the data" in err
    assert "inclination: +20.0 deg was given" in err and "the field dips +6" in err
    assert "axis-map or sign error" not in err and not out.exists()
    assert main(["calibrate", DEMO, "--inclination", "69", "-o", str(out)]) == 0
