"""``python -m ecompass heading`` ends by os._exit after main() (ecompass.cli.QUICK_EXIT): the same
status, files and streams as main() in process, on success, on a refusal and with the table on stdout."""
import subprocess
import sys

import numpy as np

from broad_edits import broad, save
from ecompass.cli import main


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "ecompass", *map(str, args)], capture_output=True)


def test_the_quick_exit_keeps_the_status_the_file_and_the_streams(tmp_path, capsys):
    path = save(tmp_path / "in.csv", broad(slice(None, None, 5)))
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["heading", path, "--fusion", "off", "-o", str(a)]) == 0
    err = capsys.readouterr().err
    r = _cli("heading", path, "--fusion", "off", "-o", b)
    assert r.returncode == 0 and a.read_bytes() == b.read_bytes()
    assert r.stderr.decode() == err.replace(str(a), str(b))


def test_the_quick_exit_flushes_the_table_on_stdout(tmp_path):
    path = save(tmp_path / "in.csv", broad(slice(None, None, 5)))
    out = tmp_path / "h.csv"
    assert main(["heading", path, "--fusion", "off", "-o", str(out)]) == 0
    r = _cli("heading", path, "--fusion", "off")
    assert r.returncode == 0 and r.stdout == out.read_bytes() and r.stdout.endswith(b"\n")


def test_the_quick_exit_keeps_a_refusals_status_and_line(tmp_path):
    a = broad(slice(None, None, 5))
    a[:, 4:7] = np.round(a[:, 4:7] * 1090 + 2048)             # counts with their zero at mid-range: refused
    path = save(tmp_path / "counts.csv", a)
    out = tmp_path / "h.csv"
    r = _cli("heading", path, "-o", out)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.decode().strip().splitlines()[-1].startswith("ecompass heading: error: ")
