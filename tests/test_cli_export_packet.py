"""`ecompass export --to motioncal --packet FILE.bin` writes the binary packet."""
import numpy as np

from ecompass import calfile
from ecompass.calfile import Calibration
from ecompass.cli import main
from ecompass.conventions import Conventions
from ecompass.export.motioncal import decode_packet


def test_packet_file_is_the_68_byte_packet(tmp_path, capsys):
    cal = Calibration(offset=np.array([0.05, -0.02, 0.1]), matrix=np.array([[1.02, 0.01, 0], [0.01, 0.97, 0],
                                                                              [0, 0, 1.01]]),
                      model="full", conventions=Conventions(), field_strength=0.45, residual_pct=0.5, samples=100)
    p = tmp_path / "cal.json"
    calfile.save(cal, str(p))
    out = tmp_path / "cal.txt"
    pkt = tmp_path / "cal.bin"
    assert main(["export", str(p), "--to", "motioncal", "-o", str(out), "--packet", str(pkt)]) == 0
    data = pkt.read_bytes()
    assert len(data) == 68
    vals = decode_packet(data)                      # checks signature and CRC
    assert np.allclose(vals["V"], np.array([0.05, -0.02, 0.1]) * 100, rtol=1e-6)   # uT
    assert data.hex() in out.read_text()


def test_packet_needs_motioncal(tmp_path, capsys):
    cal = Calibration(offset=np.zeros(3), matrix=np.eye(3), model="offset", conventions=Conventions(),
                      field_strength=0.45, residual_pct=0.5, samples=100)
    p = tmp_path / "cal.json"
    calfile.save(cal, str(p))
    assert main(["export", str(p), "--to", "px4-params", "--packet", str(tmp_path / "x.bin")]) == 2
    assert "--packet is for --to motioncal" in capsys.readouterr().err
