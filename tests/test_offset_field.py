"""Raw counts with their zero at mid-range (all three axes one sign while the sensor turns) are refused by
heading without --cal (ecompass.physical.offset_field_reason): the heading pointed at the offset, exit 0."""
import numpy as np

from broad_edits import broad as _broad, run_cli as _run, save as _save


def test_raw_counts_with_their_zero_at_mid_range_are_refused_without_a_calibration(tmp_path, capsys):
    a = _broad(slice(None, None, 4))
    a[:, 4:7] = np.round(a[:, 4:7] * 1090 + 2048)             # a 12-bit chip's counts, 0-4096
    path = _save(tmp_path / "counts.csv", a)
    out = tmp_path / "h.csv"
    rc, last = _run(capsys, "heading", path, "-o", out)
    assert rc == 2 and not out.exists()
    assert "the magnetometer keeps one sign on every axis" in last and "give --cal" in last
    # The same field centred (the offset removed, as a calibration does) is a heading.
    a[:, 4:7] -= 2048
    rc, _ = _run(capsys, "heading", _save(tmp_path / "centred.csv", a), "-o", out)
    assert rc == 0 and out.exists()
