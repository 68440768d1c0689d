"""A gyro option that contradicts the file or the accelerometer is refused where the data turn too little to
check it (ecompass.gyro_conventions._unchecked_options): PX4's sample log and the ROS bag have 8-10 windows
turning enough, so --gyro-units deg/s on their rad/s gyro, or a mirrored --gyro-axes, were fused with exit 0."""
import pytest

from ecompass.cli import main

from conftest import shared

pytest.importorskip("vqf")


def _heading(capsys, tmp_path, *args):
    out = tmp_path / "h.csv"
    rc = main(["heading", *args, "-o", str(out)])
    return rc, capsys.readouterr().err.strip().splitlines()[-1], out


@pytest.mark.parametrize("rel, fmt", [("px4/sample.ulg", "ulog"), ("ros1/phidgets_imu_upside_down.bag", "rosbag")])
def test_units_other_than_the_formats_are_refused_when_the_data_cannot_check(tmp_path, capsys, rel, fmt):
    rc, last, out = _heading(capsys, tmp_path, shared(rel), "--gyro-units", "deg/s")
    assert rc == 2 and not out.exists()
    assert f"--gyro-units deg/s: the {fmt} format stores the gyro in rad/s" in last
    assert "the data turn too little to check it" in last and "drop --gyro-units" in last
    # The format's own unit, given, is no contradiction.
    rc, last, out = _heading(capsys, tmp_path, shared(rel), "--gyro-units", "rad/s")
    assert rc == 0 and out.exists()


@pytest.mark.parametrize("rel, amap", [("px4/sample.ulg", "-x,y,z"), ("ros1/phidgets_imu_upside_down.bag", "y,x,z")])
def test_a_mirrored_gyro_map_is_refused_when_the_data_cannot_check(tmp_path, capsys, rel, amap):
    rc, last, out = _heading(capsys, tmp_path, shared(rel), "--gyro-axes", amap)
    assert rc == 2 and not out.exists()
    assert f"--gyro-axes {amap} and --accel-axes x,y,z have opposite handedness" in last
    assert "give a --gyro-axes with the accelerometer's handedness" in last
    # A proper rotation of the axes: PX4's small turns decide it (test_gyro_shifted_rows), the bag's do not.
    rc, last, out = _heading(capsys, tmp_path, shared(rel), "--gyro-axes", "y,-x,z")
    assert rc == (2 if rel.endswith(".ulg") else 0)
