"""A gyro that does not turn as the accelerometer and magnetometer do (another log's table, rows shifted)
is refused (ecompass.gyro_conventions.MAX_AXIS_ANGLE_DEG): it was fused with exit 0, every row flagged."""
import numpy as np
import pytest

from broad_edits import BROAD01, broad as _broad, run_cli as _run, save as _save
from conftest import shared


@pytest.mark.parametrize("shift, t_shift", [(0.5, 0.0), (0.9, 179.0)])
def test_a_gyro_table_from_another_part_or_log_is_refused(tmp_path, capsys, shift, t_shift):
    pytest.importorskip("vqf")
    g = _broad(suffix="_gyr.csv")
    other = g.copy()
    other[:, 1:] = np.roll(g[:, 1:], -int(shift * len(g)), axis=0)
    other[:, 0] += t_shift                 # its own clock: 10 % overlap with the data's
    side = _save(tmp_path / "other_gyr.csv", other, "t,gx,gy,gz")
    out = tmp_path / "h.csv"
    rc, last = _run(capsys, "heading", shared(BROAD01 + ".csv"), "--gyro", side, "-o", out)
    assert rc == 2 and not out.exists()
    # Half a recording away the rotation's scale already disagrees. Rolled by 90 % (rows 19.9 s behind but
    # for the wrapped tenth) the rotation finds the lag (ecompass.gyro_conventions._refuse_shifted_rows).
    if shift == 0.9:
        assert "the gyro's rows lag the data's by 19.9" in last and "not on the data's clock" in last
    else:
        assert ("the gyro does not turn as the accelerometer and magnetometer do" in last
                and "the gyro is not this recording's" in last) or "another sensor's?" in last
    # Its own gyro passes.
    rc, _ = _run(capsys, "heading", shared(BROAD01 + ".csv"), "--gyro", shared(BROAD01 + "_gyr.csv"), "-o", out)
    assert rc == 0
