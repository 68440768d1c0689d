"""Outputs never destroy anything: atomic files, special files in place, full devices, read-only folders."""
import os
import stat
import subprocess
import sys
import threading

import pytest

from ecompass import atomic
from ecompass.cli import main
from ecompass.errors import UserError

CSV = "t,ax,ay,az,mx,my,mz\n" + "".join(
    f"{i * 0.01:.2f},0.0,0.0,1.0,{0.2 + 0.001 * i:.4f},0.0,-0.4\n" for i in range(50))


@pytest.fixture
def data(tmp_path):
    p = tmp_path / "in.csv"
    p.write_text(CSV)
    return p


def run_cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "ecompass", *map(str, args)], capture_output=True, text=True, **kw)


def one_line_error(stderr: str) -> str:
    assert "Traceback" not in stderr and "Exception ignored" not in stderr, stderr
    errors = [l for l in stderr.splitlines() if ": error: " in l]
    assert len(errors) == 1, stderr
    return errors[0]


def test_new_file_is_complete_and_has_the_usual_mode(tmp_path):
    out = tmp_path / "a.txt"
    atomic.write_text(str(out), "hello\n")
    assert out.read_text() == "hello\n"
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~umask
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_existing_file_keeps_its_mode_and_failure_keeps_old_content(tmp_path):
    out = tmp_path / "a.txt"
    out.write_text("old\n")
    out.chmod(0o640)
    with pytest.raises(RuntimeError):
        with atomic.open_output(str(out)) as f:
            f.write("partial")
            raise RuntimeError("writer failed")
    assert out.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]
    atomic.write_text(str(out), "new\n")
    assert out.read_text() == "new\n" and stat.S_IMODE(out.stat().st_mode) == 0o640


def test_symlink_to_a_regular_file_is_kept(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    atomic.write_text(str(link), "new")
    assert link.is_symlink() and real.read_text() == "new"


def test_fifo_is_written_in_place(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo).read()))
    reader.start()
    atomic.write_text(str(fifo), "through the pipe\n")
    reader.join(10)
    assert got == ["through the pipe\n"]
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_character_devices_are_never_replaced():
    atomic.write_text(os.devnull, "discarded\n")
    assert stat.S_ISCHR(os.lstat(os.devnull).st_mode)
    if os.path.exists("/dev/full"):
        with pytest.raises(UserError, match="/dev/full: cannot write .no space left"):
            atomic.write_text("/dev/full", "x" * 100000)
        assert stat.S_ISCHR(os.lstat("/dev/full").st_mode)


def test_symlink_to_proc_self_fd_1_writes_to_stdout(tmp_path, data):
    link = tmp_path / "stdout-link"
    link.symlink_to("/proc/self/fd/1")
    r = run_cli("heading", data, "-o", link)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("t,") and len(r.stdout.splitlines()) == 51
    assert link.is_symlink() and os.readlink(link) == "/proc/self/fd/1"


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_stdout_on_a_full_device_is_one_line(data):
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "ecompass", "heading", str(data)], stdout=full,
                           stderr=subprocess.PIPE, text=True)
    assert r.returncode == 2
    assert "standard output: cannot write" in one_line_error(r.stderr)


def _in_child_as_nobody(fn):
    """Run ``fn`` in a forked child without root's rights (root ignores folder permissions)."""
    rd, wr = os.pipe()
    pid = os.fork()
    if pid == 0:  # child
        os.close(rd)
        try:
            if os.geteuid() == 0:
                os.setgid(65534)
                os.setuid(65534)
            msg = "ok:" + str(fn())
        except UserError as e:
            msg = "UserError:" + str(e)
        except BaseException as e:  # noqa: BLE001 - report anything to the parent
            msg = f"{type(e).__name__}:{e}"
        os.write(wr, msg.encode())
        os._exit(0)
    os.close(wr)
    out = b""
    while chunk := os.read(rd, 65536):
        out += chunk
    os.waitpid(pid, 0)
    return out.decode()


def test_read_only_folder_is_one_line():
    import tempfile
    from pathlib import Path

    # Under /tmp itself: pytest's own tmp_path is private to root, so nobody could not even look inside.
    with tempfile.TemporaryDirectory(dir="/tmp") as top:
        os.chmod(top, 0o755)
        folder = Path(top) / "ro"
        folder.mkdir()
        folder.chmod(0o555)
        _check_read_only(folder)


def _check_read_only(folder):
    got = _in_child_as_nobody(lambda: atomic.write_text(str(folder / "x.csv"), "data"))
    assert got.startswith("UserError:") and "cannot create a file in folder" in got, got
    got = _in_child_as_nobody(lambda: atomic.check_output(str(folder / "x.csv")))
    assert got.startswith("UserError:") and "permission denied" in got, got
    assert list(folder.iterdir()) == []


def test_output_checked_before_the_work(tmp_path, data, capsys):
    assert main(["heading", str(data), "-o", str(tmp_path / "nowhere" / "h.csv")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "rows" not in err  # refused before reading the data
    assert main(["heading", str(data), "-o", str(data)]) == 2
    assert "refusing to overwrite the input" in capsys.readouterr().err
    assert data.read_text() == CSV
    assert main(["heading", str(data), "-o", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_demo_out_onto_an_existing_file(tmp_path, capsys):
    f = tmp_path / "existing"
    f.write_text("keep me")
    assert main(["demo", "--out", str(f)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert f.read_text() == "keep me"
