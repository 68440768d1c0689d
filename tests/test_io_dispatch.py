"""Choosing the reader: an extension that names a format wins; other files go by content."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import shared

from ecompass import io
from ecompass.errors import UserError


@pytest.mark.parametrize("head,ext,want", [
    (b"ULog\x01\x12\x35\x01", ".dat", "ulog"),
    (b"\xa3\x95\x80", ".txt", "dataflash"),
    (b"#ROSBAG V2.0\n", ".bin", "rosbag"),
    (b"\x89MCAP0\r\n", ".data", "rosbag"),
    (b"boot\r\nRaw:1,2,3,4,5,6,7,8,9\r\n", ".csv", "motioncal"),
    (b"FMT, 128, 89, FMT, BBnNZ, Type,Length,Name,Format,Columns\n", ".log", "dataflash"),
    (b"t,ax,ay,az,mx,my,mz\n0,0,0,1,0.2,0,0.4\n", ".log", None),
])
def test_sniff_by_content(tmp_path, head, ext, want):
    p = tmp_path / ("f" + ext)
    p.write_bytes(head)
    got = io.sniff(str(p))
    assert (got[0] if got else None) == want


def test_rosbag2_folder_is_recognised_and_other_folders_are_refused(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("x: 1\n")
    assert io.sniff(str(bag)) == ("rosbag", "read_rosbag")
    other = tmp_path / "plain"
    other.mkdir()
    with pytest.raises(UserError, match=r"plain: is a folder without metadata\.yaml"):
        io.read(str(other))


def test_real_files_go_to_their_readers_whatever_their_name(tmp_path):
    import shutil

    ulg = tmp_path / "renamed.dat"
    shutil.copy(shared("px4/sample.ulg"), ulg)
    assert io.read(str(ulg)).format == "ulog"
    wrong = tmp_path / "renamed.bin"
    shutil.copy(shared("px4/sample.ulg"), wrong)
    with pytest.raises(UserError, match=r"renamed\.bin: the extension \.bin says dataflash, but the file is a PX4 "
                                        r"ULog; rename it to \.ulg"):
        io.read(str(wrong))
    csv = tmp_path / "table.log"
    csv.write_text("t,ax,ay,az,mx,my,mz\n" + "\n".join(f"{k * 0.01},0,0,1,{0.2 + k * 1e-3},0,0.4"
                                                        for k in range(20)) + "\n")
    rec = io.read(str(csv))
    assert rec.format == "csv" and len(rec) == 20
    np.testing.assert_allclose(rec.mag[:, 2], 0.4)


def test_reader_options_not_theirs_are_ignored(tmp_path):
    rec = io.read(shared("ros1/phidgets_imu_upside_down.bag"), instance=0, raw_mag=True)
    assert rec.format == "rosbag"


@pytest.mark.parametrize("body", ["# Raw: 3 readings from the logger\n", "#ROSBAG export of the run\n"])
def test_an_extension_that_names_a_format_wins_over_the_content(tmp_path, body):
    p = tmp_path / "data.csv"
    p.write_text(body + "t,ax,ay,az,mx,my,mz\n" + "\n".join(f"{k * 0.01},0,0,1,{0.2 + k * 1e-3},0,0.4"
                                                            for k in range(20)) + "\n")
    rec = io.read(str(p))
    assert rec.format == "csv" and len(rec) == 20
    # Without an extension that names a format, the content decides.
    q = tmp_path / "capture.txt"
    q.write_text("boot\n" + "".join(f"Raw:0,0,8192,0,0,0,{450 + k},0,-300\n" for k in range(12)))
    assert io.read(str(q)).format == "motioncal"
