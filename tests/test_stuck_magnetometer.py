"""A magnetometer that repeats one reading while the sensor turns is stuck: those rows are set aside (NaN)
and said (ecompass.mag_faults.stuck_rows). A heading was written through them with exit 0, unflagged for
most of the span."""
import numpy as np
import pytest

from ecompass.cli import main
from ecompass.mag_faults import stuck_rows

from broad_edits import BROAD01, broad, save
from conftest import shared


@pytest.fixture(scope="module")
def stuck(tmp_path_factory):
    a = broad()
    a[20000:30000, 4:7] = a[20000, 4:7]             # 35 s of one reading, the sensor turning
    path = tmp_path_factory.mktemp("stuck") / "stuck.csv"
    return save(path, a)


def test_the_stuck_rows_are_said_and_get_no_heading(stuck, tmp_path, capsys):
    out = tmp_path / "h.csv"
    assert main(["heading", stuck, "--fusion", "off", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    warn = [x for x in err.splitlines() if "stuck there" in x]
    assert len(warn) == 1 and warn[0].startswith(f"warning: {stuck}: magnetometer: 10000 rows in 1 run")
    assert "data rows 20001-30000" in warn[0]
    h = np.genfromtxt(out, delimiter=",", names=True)
    assert np.isnan(h["heading_deg"][20000:30000]).all() and np.all(h["mag_disturbed"][20000:30000] == 1)
    assert np.isfinite(h["heading_deg"][:20000]).mean() > 0.99


def test_fused_the_stuck_span_is_flagged(stuck, tmp_path, capsys):
    pytest.importorskip("vqf")
    out = tmp_path / "h.csv"
    assert main(["heading", stuck, "--gyro", shared(BROAD01 + "_gyr.csv"), "-o", str(out)]) == 0
    assert "stuck there" in capsys.readouterr().err
    h = np.genfromtxt(out, delimiter=",", names=True)
    assert np.all(h["mag_disturbed"][20000:30000] == 1)


def test_a_slower_magnetometer_holding_its_reading_is_not_stuck():
    # The ROS bag's magnetometer repeats about a quarter of its readings, 2-4 rows at a time.
    a = np.loadtxt(shared("ros1/phidgets_upside_down.csv"), delimiter=",", skiprows=1)
    mask, said = stuck_rows(-a[:, 1:4], a[:, 4:7])
    assert not mask.any() and not said
    # Still: one reading for 500 rows is a sensor at rest, not stuck.
    down = np.tile([0.0, 0.0, 1.0], (500, 1))
    mask, said = stuck_rows(down, np.tile([0.2, 0.0, 0.4], (500, 1)))
    assert not mask.any()


def test_calibrate_and_inspect_leave_the_stuck_rows_out(stuck, tmp_path, capsys):
    # inspect's axis search saw the stuck reading under many tilts and chose y,z,x; calibrate was then refused
    # with an axis-map reason. The rows are left out, as heading does, and said.
    assert main(["inspect", stuck]) == 0
    out = capsys.readouterr().out
    assert "axes onto accelerometer axes: x,y,z" in out
    assert "the sensor is stuck there" in out and "the inspection leaves them out" in out
    cal = tmp_path / "c.json"
    assert main(["calibrate", stuck, "-o", str(cal)]) == 0
    cap = capsys.readouterr()
    assert "mag-axes: detected x,y,z" in cap.out + cap.err and "stuck there" in cap.err
    assert cal.exists()


def test_live_thinning_takes_a_stuck_reading_once():
    # live replaying this edit stopped at "excellent" before the stuck span; were the repeated readings
    # fresh samples to its buffer, they would fill it with one field direction under many tilts. The
    # thinning keeps a reading only at a chord's distance from every kept one, so a repeat (distance 0)
    # adds nothing: the buffer after the 10 000 stuck rows is the buffer after their first row.
    from ecompass.live.engine import Engine

    a = broad(slice(0, 30000))
    a[20000:30000, 4:7] = a[20000, 4:7]
    gyro = np.full((len(a), 3), np.nan)

    def fed(n):
        eng = Engine()
        for lo in range(0, n, 100):        # batches as a device delivers them
            s = slice(lo, min(n, lo + 100))
            eng.add(a[s, 0], a[s, 1:4], gyro[s], a[s, 4:7])
        return eng

    stuck, before = fed(30000), fed(20001)
    assert stuck.received == 30000 and stuck.buffer.offered == 30000
    assert stuck.buffer.kept == before.buffer.kept and stuck.buffer.n == before.buffer.n
    for x, y in zip(stuck.buffer.arrays(), before.buffer.arrays()):
        np.testing.assert_array_equal(x, y)
    assert np.count_nonzero(np.all(stuck.buffer.mag[:stuck.buffer.n] == a[20000, 4:7], axis=1)) <= 1
