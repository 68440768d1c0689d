"""ecompass fleet: a generated fleet of 200 ULog and DataFlash logs with known truth, on a Dask LocalCluster
and on a scheduler and a worker started as separate processes; resume by content hash; the checks' formulas."""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ecompass.cli import main
from ecompass.errors import UserError

pytest.importorskip("distributed")
pytest.importorskip("pyulog")
pytest.importorskip("pymavlink")
pytest.importorskip("pyarrow")

ORDER = {"ok": 0, "warn": 1, "fail": 2, "unreadable": 3}


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """200 generated logs, checked once on a local cluster of 2 workers (the CLI, as a user runs it)."""
    from fleet_logs import write_fleet

    root = tmp_path_factory.mktemp("fleet")
    logs = write_fleet(root / "logs", 200)
    out = root / "fleet.parquet"
    html = root / "fleet.html"
    code = main(["fleet", str(root / "logs"), "--out", str(out), "--workers", "2", "--no-progress",
                 "--report", str(html)])
    assert code == 0
    from ecompass.fleet.store import read_fleet

    return root, logs, out, html, read_fleet(str(out)).to_pylist()


def test_every_log_is_a_row_that_matches_its_truth(fleet):
    _, logs, _, _, rows = fleet
    assert len(logs) == 200 and len(rows) == 200            # one magnetometer each
    bad = check_rows(logs, rows)
    assert not bad, f"{len(bad)} rows do not match their truth:\n" + "\n".join(bad)


def check_rows(logs, rows) -> list:
    """The rows that do not match their log's truth, each with why (every row is checked)."""
    by_file = {r["file"]: r for r in rows}
    bad = []
    kinds = {}
    for path, spec in logs:
        r = by_file[os.path.abspath(path)]
        kinds[spec.expect["kind"]] = kinds.get(spec.expect["kind"], 0) + 1
        try:
            check_row(r, path, spec)
        except AssertionError as e:
            bad.append(f"{Path(path).name}: {e}")
    assert set(kinds) >= {"healthy", "stale", "anomaly", "motor-warn", "motor-fail", "big-offsets", "no-gps",
                          "no-power", "throttle-only", "truncated", "garbage", "empty", "header"}
    return bad


def check_row(r, path, spec) -> None:
    """One row against its log's generating truth (raises AssertionError)."""
    from ecompass import wmm

    e = spec.expect
    where = f"{Path(path).name}: {r['verdict']} {r['reasons']}"
    if e.get("exact"):
        assert r["verdict"] == e["verdict"], where
    else:
        assert ORDER[r["verdict"]] >= ORDER[e["verdict"]], where
    if "check" in e:
        names = e["check"] if isinstance(e["check"], tuple) else (e["check"],)
        assert any(r[f"check_{c}"] == e["grade"] for c in names), where
    assert r["hash"] and len(r["hash"]) == 64
    assert r["format"] == spec.fmt
    if r["verdict"] == "unreadable":
        assert r["error"] and os.path.abspath(path) in r["error"] and r["reasons"] == [r["error"]]
        return
    assert r["vehicle_id"] == (spec.vehicle if spec.fmt == "ulog" else f"BRD_SERIAL_NUM {spec.vehicle}")
    assert r["system_id"] == spec.system_id
    if spec.broken:
        return
    # Position and date from the log's own GPS; the WMM there and then.
    if spec.gps:
        assert r["lat"] == pytest.approx(spec.lat, abs=1e-6) and r["lon"] == pytest.approx(spec.lon, abs=1e-6)
        assert r["alt_m"] == pytest.approx(spec.alt_m, abs=0.006)       # DataFlash stores cm
        assert r["date"] == spec.when.date().isoformat()
        f = wmm.field_at(spec.lat, spec.lon, spec.alt_m / 1000, spec.when.date())
        assert r["wmm_field_g"] == pytest.approx(f.intensity_gauss, rel=1e-6)
        # The onboard calibration is right in these logs except for the stale ones, so the field is the
        # local one (WMM times the anomaly), up to what the motor current adds.
        if e["kind"] in ("healthy", "anomaly", "no-gps", "no-power", "throttle-only", "big-offsets"):
            assert r["field_ratio"] == pytest.approx(spec.field_scale, rel=0.03), where
            assert abs(r["inclination_diff_deg"]) < 2.0, where
    else:
        assert r["lat"] is None and r["wmm_field_g"] is None
        assert any("no GPS" in n for n in r["notes"])
    # The onboard offsets as logged (ecompass's sign: b).
    got = np.array([r["onboard_offset_x_mg"], r["onboard_offset_y_mg"], r["onboard_offset_z_mg"]])
    assert np.allclose(got, spec.onboard_offset * 1000, atol=0.05), where
    # The fresh calibration finds the true hard iron (the WMM or, without GPS, the onboard field sets the
    # dip's sign, so every complete log has one).
    assert r["cal_model"] is not None, where
    if r["cal_model"] is not None:
        b = np.array([r["cal_offset_x_mg"], r["cal_offset_y_mg"], r["cal_offset_z_mg"]])
        assert np.allclose(b, spec.offset * 1000, atol=15.0), (where, b, spec.offset * 1000)
    # Motor interference: current where logged, throttle otherwise, none without either.
    if not spec.battery and not spec.throttle:
        assert r["motor_kind"] is None
    elif spec.battery:
        assert r["motor_kind"] == "current", where
        k = np.array([r["motor_k_x_mg"], r["motor_k_y_mg"], r["motor_k_z_mg"]])
        s = np.array([r["motor_k_x_sigma_mg"], r["motor_k_y_sigma_mg"], r["motor_k_z_sigma_mg"]])
        kt = spec.k * 1000
        if r["cal_model"] is None:
            # No fresh calibration: the fit is on the onboard field, whose calibration (soft iron D) turns
            # the interference into D k.
            kt = np.asarray(spec.onboard_soft) @ kt
        assert np.all(np.abs(k - kt) < 5 * s + 0.02 * np.abs(kt).max() + 0.05), (where, k, kt, s)
    else:
        assert r["motor_kind"] == "throttle", where
    if r["motor_kind"] is not None:
        # The hover heading error is graded, and a graded one says so in words.
        from ecompass.fleet.limits import grade

        g = grade("motor_heading_deg", r["motor_heading_error_deg"])
        assert r["check_motor_heading_deg"] == g, where
        assert g == "ok" or any("at hover" in x and "turns a level heading" in x for x in r["reasons"]), where


@pytest.fixture
def dask_port_taken():
    """Dask's default HTTP port 8787 held (unless someone else holds it already), released after the test."""
    with socket.socket() as held:
        try:
            held.bind(("127.0.0.1", 8787))
            held.listen()
        except OSError:
            pass
        yield


def test_rerun_skips_by_content_hash_and_force_redoes(fleet, tmp_path, dask_port_taken):
    root, logs, _, _, _ = fleet
    sub = tmp_path / "few"
    sub.mkdir()
    for path, _ in logs[:4]:
        os.symlink(path, sub / Path(path).name)
    out = tmp_path / "few.parquet"
    assert main(["fleet", str(sub), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    from ecompass.fleet.store import read_fleet

    first = read_fleet(str(out)).to_pylist()
    assert len(first) == 4
    # A copy of a log under another name has the same content: it is skipped too.
    (sub / "copy_of_first.ulg").write_bytes(Path(logs[0][0]).read_bytes())
    res = _run(sub, out)
    assert "5 logs found, 5 already in the output" in res and "0 checked" in res
    res = _run(sub, out, "--force")
    assert "5 logs found, 5 already in the output" in res and "5 checked" in res
    again = read_fleet(str(out)).to_pylist()
    # Redone rows replace the old ones (no duplicates; the copy now has its own), newer processing times.
    assert len(again) == 5 and {r["hash"] for r in again} == {r["hash"] for r in first}
    assert min(r["processed_utc"] for r in again) > max(r["processed_utc"] for r in first)


def _run(sub, out, *extra):
    code = subprocess.run([sys.executable, "-m", "ecompass", "fleet", str(sub), "--out", str(out), "--workers", "1",
                           "--no-progress", *extra], capture_output=True, text=True, timeout=600)
    assert code.returncode == 0, code.stderr
    # The local cluster picks a free port on 127.0.0.1 for its HTTP server: no "Port 8787 is already in use".
    assert "already in use" not in code.stderr, code.stderr
    return code.stdout


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_fleet_on_a_scheduler_and_a_worker_started_as_processes(fleet, tmp_path):
    _, logs, _, _, rows = fleet
    sub = tmp_path / "cluster"
    sub.mkdir()
    chosen = [lp for lp in logs if lp[1].expect["kind"] in ("healthy", "garbage", "motor-fail")][:6]
    for path, _ in chosen:
        os.symlink(path, sub / Path(path).name)
    port = _free_port()
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    sched = subprocess.Popen(dask + ["--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    worker = None
    try:
        addr = f"tcp://127.0.0.1:{port}"
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nworkers", "1",
                                   "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
        _wait_for_worker(addr)
        out = tmp_path / "c.parquet"
        r = subprocess.run([sys.executable, "-m", "ecompass", "fleet", str(sub), "--out", str(out),
                            "--scheduler", addr, "--no-progress"], capture_output=True, text=True, timeout=600,
                           env=env)
        assert r.returncode == 0, r.stderr
        assert f"6 checked on the cluster at {addr} (1 workers)" in r.stdout
        from ecompass.fleet.store import read_fleet

        got = {x["file"]: x for x in read_fleet(str(out)).to_pylist()}
        local = {x["file"]: x for x in rows}
        for path, _ in chosen:
            a, b = got[str(sub / Path(path).name)], local[os.path.abspath(path)]
            # The same log gives the same row on any cluster.
            assert (a["verdict"], a["hash"], a["cal_model"], a["motor_kind"]) == \
                (b["verdict"], b["hash"], b["cal_model"], b["motor_kind"])
            if a["cal_offset_x_mg"] is not None:
                assert a["cal_offset_x_mg"] == pytest.approx(b["cal_offset_x_mg"], abs=1e-6)
    finally:
        for p in (worker, sched):
            if p is not None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()


def _wait_for_worker(addr, timeout=60.0):
    from distributed import Client

    t0 = time.monotonic()
    while True:
        try:
            with Client(addr, timeout="5s") as c:
                if c.scheduler_info()["workers"]:
                    return
        except OSError:
            pass
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"no dask worker registered at {addr} within {timeout} s")
        time.sleep(0.5)


def test_user_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "x.ulg").write_bytes(b"ULog")
    f = tmp_path / "file.parquet"
    f.write_text("x")
    for argv, words in (([str(tmp_path / "empty"), "--out", str(tmp_path / "o")], "no logs"),
                        ([str(tmp_path / "nope"), "--out", str(tmp_path / "o")], "no such file"),
                        ([str(tmp_path), "--out", str(f)], "is a file"),
                        ([str(tmp_path / "one"), "--out", str(tmp_path / "o"), "--workers", "0"],
                         "--workers 0: give at least 1")):
        assert main(["fleet", *argv, "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and words in err and "Traceback" not in err, err
    # A damaged partition in the output is named, with what to do.
    out = tmp_path / "out.parquet"
    out.mkdir()
    (out / "part-bad.parquet").write_bytes(b"not parquet")
    log_dir = tmp_path / "one"
    assert main(["fleet", str(log_dir), "--out", str(out), "--no-progress", "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "part-bad.parquet: not a readable fleet partition" in err and "delete it" in err


def test_scheduler_that_is_not_there(tmp_path, capsys):
    d = tmp_path / "l"
    d.mkdir()
    (d / "a.ulg").write_bytes(b"ULog")
    port = _free_port()
    assert main(["fleet", str(d), "--out", str(tmp_path / "o"), "--scheduler", f"tcp://127.0.0.1:{port}",
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "cannot connect" in err and "dask scheduler" in err


# ---------------------------------------------------------------- the checks' formulas

def test_limits_grade_and_worst():
    from ecompass.fleet.limits import LIMITS, grade, markdown_table, worst

    assert grade("offset_mg", 299.0) == "ok" and grade("offset_mg", 301.0) == "warn"
    assert grade("offset_mg", 501.0) == "fail" and grade("offset_mg", float("nan")) == "ok"
    assert grade("field_diff_g", 0.19) == "ok" and grade("field_diff_g", 0.21) == "fail"     # no warn level
    assert worst(["ok", "warn", "ok"]) == "warn" and worst([]) == "ok"
    assert [grade("motor_heading_deg", x) for x in (8.5, 8.7, 17.1, 17.3)] == ["ok", "warn", "warn", "fail"]
    table = markdown_table()
    assert all(f"`{k}`" in table for k in LIMITS) and "EKF2_MAG_CHK_STR" in table and "LogAnalyzer" in table


def test_heading_vs_gyro_known_answers():
    from scipy.spatial.transform import Rotation

    from ecompass.fleet.checks import heading_vs_gyro

    t = np.arange(600) / 20.0
    yaw, dyaw = np.radians(30.0 * t + 40 * np.sin(t)), np.radians(30.0 + 40 * np.cos(t))
    roll, droll = np.radians(20 * np.sin(0.7 * t)), np.radians(20 * 0.7 * np.cos(0.7 * t))
    pitch, dpitch = np.radians(15 * np.sin(0.5 * t + 1)), np.radians(15 * 0.5 * np.cos(0.5 * t + 1))
    rot = Rotation.from_euler("ZYX", np.column_stack([yaw, pitch, roll]))
    # Body rates of ZYX angles (what a gyro measures).
    w = np.column_stack([droll - dyaw * np.sin(pitch),
                         dpitch * np.cos(roll) + dyaw * np.cos(pitch) * np.sin(roll),
                         -dpitch * np.sin(roll) + dyaw * np.cos(pitch) * np.cos(roll)])
    down = rot.inv().apply([0, 0, 1.0])
    mag = rot.inv().apply([0.2, 0.0, 0.4])
    g = heading_vs_gyro(t, down, mag, w)
    assert g["windows"] >= 25 and g["rms_deg"] < 0.5
    # A mirrored heading (y flipped in the field) turns the other way.
    bad = heading_vs_gyro(t, down, mag * [1, -1, 1], w)
    assert bad["rms_deg"] > 20
    assert np.isnan(heading_vs_gyro(t, down, mag, None)["rms_deg"])


def test_field_stats_known_answers():
    from ecompass.fleet.checks import field_stats

    n = 400
    rng = np.random.default_rng(0)
    down = np.tile([0, 0, 1.0], (n, 1))
    incl = np.radians(60)
    m = np.tile([0.5 * np.cos(incl), 0.0, 0.5 * np.sin(incl)], (n, 1))
    m[: n // 2] *= 1.2                                   # half the log 20 % stronger
    s = field_stats(down, m)
    assert s["inclination_deg"] == pytest.approx(60.0, abs=1e-9)
    assert s["field_change_pct"] == pytest.approx(20.0, rel=1e-9)
    assert s["field_g"] == pytest.approx(0.55, rel=1e-9)     # median of 0.5 and 0.6
    assert s["residual_pct"] == pytest.approx(100 * 0.05 / 0.55, rel=1e-9)
    assert rng is not None


def test_unreadable_log_is_a_row_with_its_error(tmp_path):
    from ecompass.fleet.health import log_health

    p = tmp_path / "broken.bin"
    p.write_bytes(b"\xa3\x95" + bytes(50))
    rows = log_health(str(p))
    assert len(rows) == 1 and rows[0]["verdict"] == "unreadable"
    assert str(p) in rows[0]["error"] and rows[0]["hash"]
    assert json.dumps(rows[0], default=str)


def test_a_task_that_raises_is_a_row_with_its_error(tmp_path, monkeypatch):
    """The check itself failing on a worker (not a bad file: log_health never raises) still gives the log a row."""
    from distributed import LocalCluster

    from ecompass.fleet import engine, health
    from ecompass.fleet.store import read_fleet

    logs = tmp_path / "logs"
    logs.mkdir()
    for name in ("a.ulg", "b.bin"):
        (logs / name).write_bytes(b"\x00" * 64)

    def boom(path, digest=None, model="auto"):
        raise RuntimeError(f"out of luck on {os.path.basename(path)}")

    # A worker thread in this process (in-process comms), so that it sees the patched check.
    monkeypatch.setattr(health, "log_health", boom)
    out = str(tmp_path / "out.parquet")
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None,
                      scheduler_kwargs={"dashboard_address": "127.0.0.1:0"}) as cluster:
        def fleet(**kw):
            return engine.run_fleet([str(logs)], out, scheduler=cluster.scheduler_address, progress=False, **kw)

        res = fleet()
        assert (res.processed, res.verdicts) == (2, {"unreadable": 2})
        rows = {os.path.basename(r["file"]): r for r in read_fleet(out).to_pylist()}
        for name in ("a.ulg", "b.bin"):
            assert rows[name]["verdict"] == "unreadable"
            assert f"the task failed on its worker (RuntimeError: out of luck on {name})" in rows[name]["error"]
            # The row carries its file's content hash, so that a rerun skips it as it skips any other row.
            assert rows[name]["hash"] == health.file_hash(str(logs / name))
        again = fleet()
        assert (again.already, again.skipped, again.processed, again.rows) == (2, 2, 0, 0)
        forced = fleet(force=True)
        assert (forced.already, forced.skipped, forced.processed, forced.verdicts) == (2, 0, 2, {"unreadable": 2})
    redone = {os.path.basename(r["file"]): r for r in read_fleet(out).to_pylist()}
    # Redone: one row per log still, the old rows replaced by newer ones.
    assert set(redone) == {"a.ulg", "b.bin"} and len(read_fleet(out)) == 2
    assert all(redone[n]["processed_utc"] > rows[n]["processed_utc"] for n in redone)


def test_file_discovery(tmp_path):
    from ecompass.fleet.discover import find_logs

    (tmp_path / "a" / "b").mkdir(parents=True)
    for name in ("a/x.ulg", "a/b/y.BIN", "a/b/z.csv", "a/.hidden.ulg", "a/b/w.txt"):
        (tmp_path / name).write_bytes(b"")
    got = [Path(p).relative_to(tmp_path).as_posix() for p in find_logs([str(tmp_path / "a")])]
    assert got == ["a/b/y.BIN", "a/x.ulg"]
    assert len(find_logs([str(tmp_path / "a")], all_formats=True)) == 4
    assert find_logs([str(tmp_path / "a" / "**" / "*.ulg")]) == [str(tmp_path / "a" / "x.ulg")]
    with pytest.raises(UserError, match="no file matches"):
        find_logs([str(tmp_path / "*.nothing")])


def test_biggest_first(tmp_path):
    from ecompass.fleet.discover import biggest_first

    for name, n in (("a.ulg", 10), ("b.bin", 300), ("c.ulg", 10), ("d.bin", 0)):
        (tmp_path / name).write_bytes(bytes(n))
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_bytes(bytes(100))
    (bag / "bag_0.mcap").write_bytes(bytes(150))        # 250 in all
    paths = [str(tmp_path / n) for n in ("a.ulg", "b.bin", "c.ulg", "d.bin", "bag", "gone.ulg")]
    got = [os.path.basename(p) for p in biggest_first(paths)]
    assert got == ["b.bin", "bag", "a.ulg", "c.ulg", "d.bin", "gone.ulg"]


def test_a_given_client_runs_the_biggest_logs_first_and_stays_open(tmp_path):
    """run_fleet on a client the caller made (one worker, so the tasks run one after another): the biggest file
    is checked first, and the caller's client still works afterwards."""
    from ecompass.fleet import engine
    from ecompass.fleet.store import read_fleet

    logs = tmp_path / "logs"
    logs.mkdir()
    sizes = {"small.ulg": 100, "big.bin": 9000, "mid.ulg": 3000, "tiny.bin": 10}
    for name, n in sizes.items():
        (logs / name).write_bytes(bytes(n))
    cluster, client = engine.local_cluster(1)
    try:
        res = engine.run_fleet([str(logs)], str(tmp_path / "out.parquet"), client=client, progress=False)
        assert res.processed == 4 and res.cluster == "the given client's cluster (1 workers)"
        rows = sorted(read_fleet(str(tmp_path / "out.parquet")).to_pylist(), key=lambda r: r["processed_utc"])
        assert [os.path.basename(r["file"]) for r in rows] == sorted(sizes, key=lambda n: -sizes[n])
        assert client.submit(sum, [1, 2]).result() == 3
    finally:
        client.close()
        cluster.close()


def test_a_results_batch_ends_when_every_task_left_has_completed(monkeypatch):
    """The client waits up to GATHER_S for more results after the first of a batch, but no longer than it takes
    the tasks left to complete: it waits once, on the event set when no task is left running (not on a clock:
    no sleep), and the batch's results come with one gather."""
    from ecompass.fleet import engine

    class Fut:
        status = "finished"

        def __init__(self, key):
            self.key = key

    class Pending:                  # as_completed's futures / count / next_batch / is_empty, on a script
        def __init__(self):
            self.futures = {Fut("c"): 1}            # still running
            self.ready = [Fut("a"), Fut("b")]       # completed

        def count(self):
            return len(self.futures) + len(self.ready)

        def is_empty(self):
            return not self.count()

        def next_batch(self, block=True):
            assert block is False or self.ready, "a blocking wait would hang"
            got, self.ready = self.ready, []
            return got

    class NoneRunning:              # the event: the last task completes while the client waits on it
        def __init__(self, pending):
            self.pending, self.waits = pending, []

        def wait(self, timeout):
            self.waits.append((len(self.pending.futures), timeout))
            self.pending.ready += list(self.pending.futures)
            self.pending.futures.clear()
            return True

    class Client:
        gathers = []

        def gather(self, futs):
            self.gathers.append([f.key for f in futs])
            return [f"rows of {f.key}" for f in futs]

    def no_sleep(s):
        raise AssertionError(f"slept {s} s: the wait is on the event, not a clock")

    monkeypatch.setattr(engine.time, "sleep", no_sleep)
    client, pending = Client(), Pending()
    event = NoneRunning(pending)
    got = [(f.key, r) for f, r in engine._results(client, pending, 60.0, none_running=event)]
    assert got == [("a", "rows of a"), ("b", "rows of b"), ("c", "rows of c")]
    assert event.waits == [(1, 60.0)] and client.gathers == [["a", "b", "c"]]


def test_the_none_running_event_is_set_when_the_last_task_completes():
    """_none_running on a real as_completed of a 1-worker cluster, its tasks held by a Dask Event: not set while
    they are held, set once the last has completed (the 120 s only keeps a broken event from hanging the
    suite), with every result then taken by next_batch."""
    from distributed import Event, as_completed

    from ecompass.fleet import engine

    def held(event, i):             # defined here: pickled by value, the worker cannot import this module
        from distributed import Event

        Event(event).wait()
        return i

    cluster, client = engine.local_cluster(1)
    try:
        go = Event(client=client)
        futs = [client.submit(held, go.name, i, pure=False) for i in range(3)]
        pending = as_completed(futs)
        none_running = engine._none_running(client, pending)
        assert not none_running.wait(0.2), "set while every task was still held"
        go.set()
        assert none_running.wait(120), "not set when the last task completed"
        assert not pending.futures and sorted(f.result() for f in pending.next_batch(block=False)) == [0, 1, 2]
    finally:
        client.close()
        cluster.close()


def test_the_partition_writer_loads_parquet_with_its_first_rows(tmp_path):
    """PartitionWriter imports the Parquet writer when its first rows arrive (mid-run), not at its first partition
    (after the last log of a short run); in a fresh interpreter, where nothing else has imported it."""
    code = ("import sys; from ecompass.fleet.store import PartitionWriter; w = PartitionWriter(sys.argv[1]); "
            "before = 'pyarrow.parquet' in sys.modules; w.add([{'file': 'x'}]); "
            "print(before, 'pyarrow.parquet' in sys.modules, len(w.files))")
    got = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, check=True)
    assert got.stdout.split() == ["False", "True", "0"]


def test_a_field_near_the_site_s_wmm_field_is_not_a_units_error():
    """0.85 G (a 1.5x anomaly at a 0.57 G site) is outside the Earth's 0.22-0.67 G: refused as units
    without the site's field; with the WMM's 0.57 G it is the site's field, flagged by its ratio; 10x
    away from the site's field it is still a units error."""
    from synth import attitudes, body_samples

    from ecompass import pipeline
    from ecompass.conventions import Conventions
    from ecompass.fit import CalibrationRefused
    from ecompass.normalise import Normalised

    rot = attitudes(600, seed=3, max_tilt_deg=60)
    down, mag = body_samples(rot, field_g=0.85, inclination_deg=65)
    b = np.array([0.05, -0.03, 0.02])
    norm = Normalised(np.arange(600) / 10.0, down, mag + b, None, Conventions(frame="z-down"))
    with pytest.raises(CalibrationRefused, match="units"):
        pipeline.calibrate(norm, model="offset")
    cal = pipeline.calibrate(norm, model="offset", reference_field_g=0.57).calibration
    assert np.allclose(cal.offset, b, atol=1e-6)
    assert cal.quality["field_ratio_wmm"] == pytest.approx(0.85 / 0.57, rel=1e-3)
    with pytest.raises(CalibrationRefused, match="units"):
        pipeline.calibrate(norm, model="offset", reference_field_g=0.085)


def test_onboard_interference_fit_with_a_free_field_strength():
    """An interference fitted on an already calibrated field: the field strength measured with it
    (median |m|) is not the field without it, so it is fitted too; held, k_z comes out wrong."""
    from synth import attitudes, body_samples

    from ecompass.fit.motor import fit_motor

    n = 800
    rot = attitudes(n, seed=5, max_tilt_deg=35)
    down, mag = body_samples(rot, field_g=0.45, inclination_deg=60)
    rng = np.random.default_rng(2)
    u = 4 + 24 * rng.uniform(size=n)
    k = np.array([0.0011, -0.0002, 0.0035])
    m = mag + np.outer(u, k) + rng.normal(0, 0.0015, (n, 3))
    f_med = float(np.median(np.linalg.norm(m, axis=1)))
    free = fit_motor(down, m, u, "current", np.zeros(3), np.eye(3), f_med, "offset", free_field=True)
    assert np.all(np.abs(free.coefficients - k) < 5 * free.sigma), (free.coefficients, free.sigma)
    assert free.field_strength == pytest.approx(0.45, rel=0.01)
    held = fit_motor(down, m, u, "current", np.zeros(3), np.eye(3), f_med, "none")
    assert np.max(np.abs(held.coefficients - k) / held.sigma) > 5
    with pytest.raises(ValueError):
        fit_motor(down, m, u, "current", np.zeros(3), np.eye(3), f_med, "full", free_field=True)


def test_fleet_report_in_headless_chromium(fleet):
    """The fleet page in real headless Chromium with the network cut: every figure renders, no console
    errors, no external requests, the table sorts by a clicked header, and each row links to its file."""
    import re
    from urllib.parse import unquote, urlparse

    from browser import chromium_path, open_page

    chromium_path()
    _, logs, _, html_path, rows = fleet
    text = html_path.read_text(encoding="utf-8")
    assert not re.search(r"<(script|link|img|iframe)[^>]+(src|href)=[\"']?(https?:)?//", text, re.I)
    from ecompass.fleet.report import TABLE_COLUMNS

    col = [t for _, t in TABLE_COLUMNS]
    ratio_col = col.index("field / WMM")
    with open_page(html_path) as b:
        page = b.page
        page.wait_for_selector("body[data-rendered]")
        plots = page.eval_on_selector_all("div.plot", "els => els.map(e => [e.id, e.dataset.rendered || '', "
                                                      "e.querySelectorAll('svg.main-svg, canvas').length])")
        links = page.eval_on_selector_all("#fleet-table tbody tr td:first-child a", "els => els.map(a => a.href)")

        def column(i):
            return page.eval_on_selector_all(f"#fleet-table tbody tr td:nth-child({i + 1})",
                                             "els => els.map(e => e.dataset.v)")

        head = page.locator("#fleet-table thead th").nth(ratio_col)
        head.click()
        asc = column(ratio_col)
        sorted_flag = page.evaluate("document.body.dataset.sorted")
        head.click()
        desc = column(ratio_col)
        page.locator("#fleet-table thead th").nth(col.index("verdict")).click()
        verdicts = column(col.index("verdict"))
        b.screenshot("fleet-report")
        errors, external = list(b.console_errors), list(b.external_requests)
    assert [p[0] for p in plots] == ["plot-verdicts", "plot-field-ratio", "plot-offset-drift", "plot-interference"]
    assert all(p[1] == "1" and p[2] > 0 for p in plots), plots
    assert errors == [] and external == []
    # Sorted numerically, empty cells (no GPS, unreadable) last either way.
    nums = [float(v) for v in asc if v != ""]
    assert len(asc) == len(rows) == 200 and nums == sorted(nums) and all(v == "" for v in asc[len(nums):])
    assert sorted_flag == f"{ratio_col}a"
    dnums = [float(v) for v in desc if v != ""]
    assert dnums == sorted(nums, reverse=True) and all(v == "" for v in desc[len(dnums):])
    assert verdicts == sorted(verdicts)
    # Every row links to its own log (a relative link, resolved by the browser against the page).
    got = sorted(unquote(urlparse(u).path) for u in links)
    assert got == sorted(os.path.abspath(p) for p, _ in logs)


def test_a_ros_bag_s_gps_and_battery_current_feed_its_row(tmp_path):
    """A rosbag2 (MCAP) with NavSatFix and BatteryState, written with rosbags as the bag tests do: the row
    has the bag's own position and date, the WMM there, and the interference fitted on its current."""
    pytest.importorskip("rosbags")
    from datetime import datetime, timezone

    from ecompass import wmm
    from ecompass.fleet.health import file_hash, log_health
    from fleet_logs import LogSpec, write_log

    a = np.array([[1.04, 0.02, 0.0], [0.02, 0.97, 0.01], [0.0, 0.01, 1.01]])
    b = np.array([0.07, -0.04, 0.10])
    k = np.array([0.0012, -0.0008, 0.0015])              # G/A, body FRD
    spec = LogSpec(name="robot", fmt="rosbag", vehicle="7", system_id=0, lat=-33.9, lon=151.2, alt_m=40.0,
                   when=datetime(2027, 3, 14, 9, 30, tzinfo=timezone.utc), offset=b, soft=a, k=k,
                   onboard_offset=b, onboard_soft=np.linalg.inv(a), n=600, seed=4)
    path = write_log(spec, tmp_path)
    (r,) = log_health(path, file_hash(path))
    assert r["format"] == "rosbag" and r["verdict"] != "unreadable", r["reasons"]
    assert r["lat"] == pytest.approx(spec.lat, abs=1e-9) and r["lon"] == pytest.approx(spec.lon, abs=1e-9)
    assert r["date"] == "2027-03-14" and "NavSatFix" in r["gps_source"]
    f = wmm.field_at(spec.lat, spec.lon, spec.alt_m / 1000, spec.when.date())
    assert r["wmm_field_g"] == pytest.approx(f.intensity_gauss, rel=1e-6)
    assert r["wmm_inclination_deg"] < 0                    # southern: the WMM dip set the fresh fit's sign
    # A bag has no autopilot-corrected field: the field checks are on the fresh calibration's, and say so.
    assert r["field_ratio"] == pytest.approx(1.0, abs=0.05) and r["check_field_change_pct"] == "ok"
    assert any("fresh ecompass calibration's field" in n for n in r["notes"])
    assert r["verdict"] == "ok", r["reasons"]
    flu = np.array([1.0, -1.0, -1.0])                    # the bag's axes: body FRD turned about x
    assert r["cal_model"] is not None
    cal_b = np.array([r["cal_offset_x_mg"], r["cal_offset_y_mg"], r["cal_offset_z_mg"]])
    assert np.allclose(cal_b, b * 1000 * flu, atol=15.0), cal_b
    assert r["motor_kind"] == "current" and "BatteryState" in r["motor_source"]
    got = np.array([r["motor_k_x_mg"], r["motor_k_y_mg"], r["motor_k_z_mg"]])
    s = np.array([r["motor_k_x_sigma_mg"], r["motor_k_y_sigma_mg"], r["motor_k_z_sigma_mg"]])
    want = k * 1000 * flu                                # mG/A
    assert np.all(np.abs(got - want) < 5 * s + 0.05), (got, want, s)
    # Without the two topics the row says what it could not do.
    spec.gps, spec.battery, spec.name = False, False, "robot_bare"
    (r,) = log_health(write_log(spec, tmp_path), None)
    assert r["lat"] is None and r.get("motor_kind") is None
    assert any("no GPS" in n for n in r["notes"]) and any("no battery current" in n for n in r["notes"])


def test_local_cluster_workers_freeze_their_heap():
    """The engine's local cluster: its workers' module objects are out of the garbage collector's full walks."""
    import gc

    from ecompass.fleet.engine import local_cluster

    cluster, client = local_cluster(1)
    try:
        frozen = client.run(gc.get_freeze_count)
        assert len(frozen) == 1 and all(n > 20000 for n in frozen.values()), frozen
    finally:
        client.close()
        cluster.close()
    # Dask's defaults (the bench's comparison) leave the heap alone.
    cluster, client = local_cluster(1, tuned=False)
    try:
        assert all(n == 0 for n in client.run(gc.get_freeze_count).values())
    finally:
        client.close()
        cluster.close()


def test_the_progress_bar_shows_the_counts_of_the_log_just_done():
    """Each redraw of the bar carries the counts that include the log it steps over (it used to show the log
    before's: "1/2 ... checked 0, remaining 2")."""
    import io

    from tqdm import tqdm

    from ecompass.fleet import engine

    buf = io.StringIO()
    run = engine.FleetRun(logs=2)
    bar = tqdm(total=2, unit="log", file=buf, mininterval=0, miniters=1)
    for k, failed in ((1, 0), (2, 1)):
        run.processed = k
        engine._tick(bar, failed, run)
        shown = buf.getvalue().split("\r")[-1]
        assert f"{k}/2" in shown and f"checked {k}, unreadable {failed}, skipped 0, remaining {2 - k}" in shown, shown
    bar.close()


def test_fleet_on_the_real_px4_log_and_ros_bag(shared_data, tmp_path):
    """The real ULog and ROS1 bag of ../shared/data through the command: each a row with DATA.md's facts, and the
    bag's fresh calibration the one ``ecompass calibrate`` fits on the same file."""
    import hashlib

    from ecompass.fleet.store import read_fleet

    ulg, bag = shared_data("px4/sample.ulg"), shared_data("ros1/phidgets_imu_upside_down.bag")
    out, cal = tmp_path / "fleet.parquet", tmp_path / "bag.json"
    assert main(["fleet", ulg, bag, "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    rows = {r["format"]: r for r in read_fleet(str(out)).to_pylist()}
    assert sorted(rows) == ["rosbag", "ulog"] and len(read_fleet(str(out))) == 2
    for r, path in ((rows["ulog"], ulg), (rows["rosbag"], bag)):
        with open(path, "rb") as f:
            assert r["hash"] == hashlib.sha256(f.read()).hexdigest()
        assert r["verdict"] in ("ok", "warn"), r["reasons"]
        # Neither log has a GPS fix with a date: no WMM comparison, and said so.
        assert r["wmm_field_g"] is None and any("no GPS fix" in n for n in r["notes"]), r["notes"]
        assert r["gyro_windows"] > 30 and np.isfinite(r["gyro_heading_deg"])
    px4 = rows["ulog"]
    # DATA.md: 69 s; PX4 had applied offsets of (0.0282, -0.2002, -0.1369) G, which the row reads from CAL_MAG0_*.
    assert px4["duration_s"] == pytest.approx(69.0, abs=0.5)
    got = [px4[f"onboard_offset_{a}_mg"] for a in "xyz"]
    assert got == pytest.approx([28.2, -200.2, -136.9], abs=0.1)
    # The heading covers about 28 deg: no calibration, and the row says it is the coverage.
    assert px4["cal_model"] is None and "turn through at least 90 deg" in px4["cal_refused"]
    ros = rows["rosbag"]
    assert ros["duration_s"] == pytest.approx(13964 / 250.0, rel=0.01)          # 13964 messages at 250 Hz
    assert main(["calibrate", bag, "-o", str(cal)]) == 0
    fitted = json.loads(cal.read_text())
    assert ros["cal_model"] == fitted["model"] == "2d"
    assert [ros[f"cal_offset_{a}_mg"] for a in "xyz"] == pytest.approx([1e3 * v for v in fitted["offset"]], abs=1e-6)
    assert ros["cal_field_g"] == pytest.approx(fitted["field_strength"], rel=1e-9)
    # DATA.md: the raw horizontal circle's centre is at about (0.060, 0.204) G (an ellipse here, so within 25 mG).
    assert ros["cal_offset_x_mg"] == pytest.approx(60, abs=25) and ros["cal_offset_y_mg"] == pytest.approx(204, abs=25)
