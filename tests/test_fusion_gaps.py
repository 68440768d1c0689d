"""Rows missing from a fused recording: the filter restarts after a time gap instead of stepping over it.

VQF steps by the median interval, so across a gap it integrates one step of gyro for the whole time
without rows. On BROAD 01 with 2 s cut out, that left the offline heading 9-15 deg off in the seconds after
each gap; restarted after it, the heading is as good as on the uncut recording. A gap up to
ecompass.fusion.BRIDGE_MAX_S (0.07 s) is bridged instead: the filter steps on through it at its own rate with
the gyro rate interpolated, closer to the uncut heading than a restart (bench/fusion_gaps.py).
"""
import subprocess
import sys

import numpy as np
import pytest

from conftest import shared
from ecompass import fuse
from ecompass.evaluate import wrap180
from ecompass.fusion import GAP_STEPS, gap_starts
from ecompass.orientation_error import error_angles_deg

CUTS = [(50.0, 52.0), (100.0, 102.0), (150.0, 152.0)]


def _broad01():
    base = shared("broad/01_undisturbed_slow_rotation_A.csv")[:-4]
    tab = np.loadtxt(base + ".csv", delimiter=",", skiprows=1)
    gyr = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)[:, 1:]
    truth = np.loadtxt(base + "_truth.csv", delimiter=",", skiprows=1)
    keep = np.ones(len(tab), bool)
    for a, b in CUTS:
        keep &= ~((tab[:, 0] >= a) & (tab[:, 0] < b))
    return base, tab, gyr, truth[:, 4:8], keep


def _heading_errors(q, ref):
    h, _, _ = error_angles_deg(q, ref)
    return h


def test_gaps_are_found_from_the_median_step():
    t = np.concatenate([np.arange(100) * 0.01, 1.5 + np.arange(50) * 0.01])
    assert list(gap_starts(t, 0.01)) == [100]
    assert gap_starts(np.arange(10) * 0.01, 0.01).size == 0
    t2 = np.arange(20) * 0.25
    t2[10:] += (GAP_STEPS - 1) * 0.25          # exactly 5 steps apart: no gap; a little more is one
    assert gap_starts(t2, 0.25).size == 0
    t2[10:] += 0.25
    assert list(gap_starts(t2, 0.25)) == [10]


def test_broad_01_with_rows_cut_out_keeps_its_heading_after_each_gap():
    _, tab, gyr, ref, keep = _broad01()
    t, down, mag = tab[:, 0], -tab[:, 1:4], tab[:, 4:7]
    full = fuse(t, down, mag, gyr, earth="enu")
    k = np.flatnonzero(keep)
    cut = fuse(t[k], down[k], mag[k], gyr[k], earth="enu")
    assert any("3 time gaps" in m and "restarts" in m for m in cut.messages)
    e_full, e_cut = _heading_errors(full.q[k], ref[k]), _heading_errors(cut.q, ref[k])
    off = np.degrees(np.angle(np.nanmean(np.exp(1j * np.radians(e_full)))))   # the reference's own offset
    for a, b in CUTS:
        after = (t[k] >= b) & (t[k] < b + 10.0)
        rms = lambda e: float(np.sqrt(np.nanmean(wrap180(e[after] - off) ** 2)))  # noqa: E731
        # Stepped over, this gap left 8.5-9.1 deg here (2-10 s) and 10-15 deg in the first 2 s.
        assert rms(e_cut) < 3.0 and rms(e_cut) < rms(e_full) + 1.5


def test_cli_says_where_it_restarted(tmp_path):
    base, tab, gyr, _, keep = _broad01()
    head = open(base + ".csv").readline().strip()
    data, gpath = tmp_path / "cut.csv", tmp_path / "cut_gyr.csv"
    np.savetxt(data, tab[keep], delimiter=",", header=head, comments="", fmt="%.6f")
    ghead = open(base + "_gyr.csv").readline().strip()
    np.savetxt(gpath, np.column_stack([tab[keep, 0], gyr[keep]]), delimiter=",", header=ghead, comments="", fmt="%.6f")
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", str(data), "--gyro", str(gpath),
                        "-o", str(tmp_path / "h.csv")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    note = [ln for ln in r.stderr.splitlines() if "time gaps" in ln]
    assert len(note) == 1 and "3 time gaps longer than 5 sample steps" in note[0] and "restarts after each" in note[0]


def test_online_the_note_says_the_heading_settles_after_each_restart():
    # The causal filter starts afresh after a restart and settles over ecompass.fusion.ONLINE_SETTLE_S (20 s,
    # measured on BROAD there). The note said only that it restarts.
    from ecompass.fusion import ONLINE_SETTLE_S

    _, tab, gyr, _, _ = _broad01()
    keep = np.ones(len(tab), bool)
    keep[25000:25000 + 2857] = False
    k = np.flatnonzero(keep)
    t, down, mag = tab[k, 0], -tab[k, 1:4], tab[k, 4:7]
    on = fuse(t, down, mag, gyr[k], earth="enu", mode="online")
    note = [m for m in on.messages if "time gap" in m]
    assert len(note) == 1 and f"settles over about {ONLINE_SETTLE_S:.0f} s" in note[0]
    assert f"from {t[25000]:.2f} s to {t[25000] + ONLINE_SETTLE_S:.2f} s" in note[0]
    off = fuse(t, down, mag, gyr[k], earth="enu")
    assert not any("settles" in m for m in off.messages)


def _online_errors(k):
    """BROAD 01's rows ``k`` fused online: the result, its heading error and the uncut online run's on the same rows
    (degrees, the reference's own offset removed), the times, the movement mask of those rows and the uncut run's
    RMS over the whole recording's movement (1.08 deg)."""
    base, tab, gyr, ref, _ = _broad01()
    movement = np.loadtxt(base + "_truth.csv", delimiter=",", skiprows=1)[:, 9] > 0
    t, down, mag = tab[:, 0], -tab[:, 1:4], tab[:, 4:7]
    full = fuse(t, down, mag, gyr, earth="enu", mode="online")
    e_full = _heading_errors(full.q, ref)
    off = np.degrees(np.angle(np.nanmean(np.exp(1j * np.radians(e_full)))))
    cut = fuse(t[k], down[k], mag[k], gyr[k], earth="enu", mode="online")
    e_cut = _heading_errors(cut.q, ref[k])
    e_full = wrap180(e_full - off)
    normal = float(np.sqrt(np.nanmean(e_full[movement] ** 2)))
    return cut, wrap180(e_cut - off), e_full[k], t[k], movement[k], normal


def _rms(e):
    return float(np.sqrt(np.nanmean(e ** 2)))


def test_online_rows_settling_after_a_restart_are_flagged():
    # A 2 s gap at 100 s: the fresh filter after it is 1.96 deg RMS off over its 20 s of settling rows, where the
    # uncut run is 0.55 deg on the same rows; the rows after them are 0.67 deg (the uncut run's movement: 1.08).
    # VQF's own rejection (mag_disturbed) covers a quarter of the settling rows; they carried no flag before.
    from ecompass.fusion import ONLINE_SETTLE_S

    t_all = _broad01()[1][:, 0]
    k = np.flatnonzero(~((t_all >= 100.0) & (t_all < 102.0)))
    cut, e, e_uncut, t, movement, normal = _online_errors(k)
    restart = t[np.searchsorted(t, 102.0)]
    want = (t < t[0] + ONLINE_SETTLE_S) | ((t >= restart) & (t < restart + ONLINE_SETTLE_S))
    assert np.array_equal(cut.settling, want)
    after = cut.settling & (t >= restart)
    assert _rms(e[after]) > 1.5 and _rms(e[after]) > 2.0 * _rms(e_uncut[after])
    later = ~cut.settling & (t >= restart) & movement
    assert _rms(e[later]) < normal
    assert cut.mag_disturbed[after].mean() < 0.5          # the new flag is not the disturbance flag again


def test_online_start_of_a_recording_that_starts_moving_is_flagged_alike():
    # The filter at a recording's start is the same fresh filter as after a restart: BROAD 01 from 100 s (turning)
    # is 3.00 deg RMS off in its first 10 s and 2.29 over its first 20 s (flagged), where the uncut run (settled
    # over the first 40 s, at rest and flagged mag_disturbed by VQF's rejection there) is 0.54 and 0.55; the rows
    # after them are 0.60 deg off, within the uncut run's 1.08 over the movement.
    from ecompass.fusion import ONLINE_SETTLE_S

    k = np.flatnonzero(_broad01()[1][:, 0] >= 100.0)
    cut, e, e_uncut, t, movement, normal = _online_errors(k)
    assert np.array_equal(cut.settling, t < t[0] + ONLINE_SETTLE_S)
    first = t < t[0] + 10.0
    assert _rms(e[first]) > 2.0 and _rms(e[first]) > 3.0 * _rms(e_uncut[first])
    assert _rms(e[cut.settling]) > 3.0 * _rms(e_uncut[cut.settling])
    assert _rms(e[~cut.settling & movement]) < normal


def test_offline_has_no_settling_rows():
    _, tab, gyr, _, _ = _broad01()
    res = fuse(tab[:5000, 0], -tab[:5000, 1:4], tab[:5000, 4:7], gyr[:5000], earth="enu")
    assert res.settling is None


def test_settling_rows_follow_the_filters_own_rows():
    # Output rows at 10 Hz, the filter's (an IMU's) at 100 Hz with a restart at 5.0 s: a 2 s settling span.
    from ecompass.fusion import settling_rows

    t = np.arange(0.0, 10.0, 0.1)
    t_imu = np.concatenate([np.arange(0.0, 4.0, 0.01), np.arange(5.0, 10.0, 0.01)])
    starts = np.array([400])
    got = settling_rows(t, t_imu, starts, settle_s=2.0)
    assert np.array_equal(got, (t < 2.0 - 1e-9) | ((t >= 5.0 - 1e-9) & (t < 7.0 - 1e-9)))
    assert settling_rows(t, t_imu, np.array([], int), settle_s=2.0).sum() == 20
    assert settling_rows(np.array([-1.0, 0.5]), t_imu, starts, settle_s=0.1).tolist() == [True, False]


def test_cli_online_writes_the_settling_bit(tmp_path):
    # The gap at 50-52 s as the command line sees it: heading_flags is 1 on the settling rows and 0 elsewhere,
    # the note names its spans; offline the column is not written (the uncut recording's output is unchanged).
    base, tab, gyr, _, keep = _broad01()
    head = open(base + ".csv").readline().strip()
    k = np.flatnonzero(~((tab[:, 0] >= 50.0) & (tab[:, 0] < 52.0)))
    data, gpath = tmp_path / "cut.csv", tmp_path / "cut_gyr.csv"
    np.savetxt(data, tab[k], delimiter=",", header=head, comments="", fmt="%.6f")
    np.savetxt(gpath, np.column_stack([tab[k, 0], gyr[k]]), delimiter=",", header="t,gx,gy,gz", comments="",
               fmt="%.6f")
    out = tmp_path / "h.csv"
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", str(data), "--gyro", str(gpath),
                        "--filter-mode", "online", "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    h = np.genfromtxt(out, delimiter=",", names=True)
    t = tab[k, 0]
    restart = t[np.searchsorted(t, 52.0)]
    want = (t < 20.0) | ((t >= restart) & (t < restart + 20.0))
    assert np.array_equal(h["heading_flags"] == 1, want) and set(np.unique(h["heading_flags"])) == {0.0, 1.0}
    note = [ln for ln in r.stderr.splitlines() if ln.startswith("note: heading_flags")]
    assert len(note) == 1 and "(0.0-20.0 s, 52.0-72.0 s)" in note[0]
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", str(data), "--gyro", str(gpath),
                        "-o", str(tmp_path / "off.csv")], capture_output=True, text=True)
    assert r.returncode == 0 and "heading_flags" not in open(tmp_path / "off.csv").readline()
    assert "heading_flags" not in r.stderr


# Bridging (ecompass.fusion.BRIDGE_MAX_S, bench/fusion_gaps.py): a gap up to 0.07 s is stepped through at the
# filter's own rate with the gyro rate interpolated across it, so its rotation is integrated and the attitude kept.
SHORT_AT = (50.0, 72.0, 94.0, 116.0, 138.0)


def _short_cut(length):
    base, tab, gyr, ref, _ = _broad01()
    keep = np.ones(len(tab), bool)
    for p in SHORT_AT:
        keep &= ~((tab[:, 0] >= p) & (tab[:, 0] < p + length))
    return tab, gyr, ref, np.flatnonzero(keep)


def _after_rms(t, e, length, window):
    after = np.zeros(len(t), bool)
    for p in SHORT_AT:
        after |= (t >= p + length) & (t < p + length + window)
    return _rms(e[after])


def test_bridge_integrates_the_gaps_rotation():
    from ecompass.fusion import bridge

    t = np.concatenate([np.arange(10) * 0.01, 0.163 + np.arange(5) * 0.01])    # a 0.073 s gap before row 10
    rate = np.tile([0.0, 0.0, 2.0], (15, 1))
    acc, mag = np.ones((15, 3)), np.full((15, 3), 0.3)
    g, a, m, real = bridge(t, 0.01, np.array([10]), rate, acc, mag, interp_mag=True)
    assert len(g) == 15 + 6 and list(real[:10]) == list(range(10)) and real[10] == 16
    # The filter integrates each row's rate over one step: across the gap (6 virtual steps and row 10's own)
    # that is the gap's 0.073 s of 2 rad/s.
    assert np.sum(g[10:17, 2]) * 0.01 == pytest.approx(2.0 * 0.073, rel=1e-12)
    assert np.all(a[10:16] == 0.0) and np.allclose(m[10:16], 0.3)
    _, _, m0, _ = bridge(t, 0.01, np.array([10]), rate, acc, mag)
    assert np.all(m0[10:16] == 0.0)                  # the causal filter skips a zero field


@pytest.mark.parametrize("mode, window, uncut, restarted",
                         [("offline", 10.0, 1.23, 1.58), ("online", 20.0, 1.06, 1.99)])
def test_broad_01_short_gaps_are_bridged_close_to_the_uncut_heading(mode, window, uncut, restarted):
    # 50 ms cut out at five places in the movement: bridged, the heading over the rows after each gap is within
    # 0.05 deg of the uncut run's on the same rows (offline 1.21 against 1.23, online 1.10 against 1.06);
    # restarted (the behaviour before, bridge_s=0) it was 1.58 / 1.99 deg.
    tab, gyr, ref, k = _short_cut(0.05)
    t, down, mag = tab[:, 0], -tab[:, 1:4], tab[:, 4:7]
    full = fuse(t, down, mag, gyr, earth="enu", mode=mode)
    e_full = _heading_errors(full.q, ref)
    off = np.degrees(np.angle(np.nanmean(np.exp(1j * np.radians(e_full)))))
    got = {}
    for bridge_s in (None, 0.0):
        kw = {} if bridge_s is None else {"bridge_s": bridge_s}
        r = fuse(t[k], down[k], mag[k], gyr[k], earth="enu", mode=mode, **kw)
        got[bridge_s] = (r, _after_rms(t[k], wrap180(_heading_errors(r.q, ref[k]) - off), 0.05, window))
    e_uncut = _after_rms(t[k], wrap180(e_full[k] - off), 0.05, window)
    assert e_uncut == pytest.approx(uncut, abs=0.01)
    bridged, restarted_now = got[None][1], got[0.0][1]
    assert abs(bridged - e_uncut) < 0.1
    assert restarted_now == pytest.approx(restarted, abs=0.05) and restarted_now > bridged + 0.3
    note = [m for m in got[None][0].messages if "time gap" in m]
    assert len(note) == 1 and "5 time gaps" in note[0] and "bridged" in note[0] and "restarts" not in note[0]
    assert "after 94.00 s (0.053 s)" in note[0]
    if mode == "online":
        assert np.array_equal(got[None][0].settling, t[k] < t[0] + 20.0)        # only the start settles


def test_a_gap_longer_than_the_bridge_limit_still_restarts():
    # 0.1 s: bridged, the online heading was worse than restarted on BROAD 01 (2.28 against 1.78 deg over the 20 s
    # after each gap), so it restarts and its rows settle; 50 ms gaps in the same recording are bridged.
    from ecompass.fusion import BRIDGE_MAX_S

    _, tab, gyr, _, _ = _broad01()
    t_all = tab[:, 0]
    keep = ~((t_all >= 60.0) & (t_all < 60.1)) & ~((t_all >= 90.0) & (t_all < 90.05))
    k = np.flatnonzero(keep)
    t = t_all[k]
    on = fuse(t, -tab[k, 1:4], tab[k, 4:7], gyr[k], earth="enu", mode="online")
    notes = [m for m in on.messages if "time gap" in m]
    assert BRIDGE_MAX_S == 0.07 and len(notes) == 2
    assert "1 time gap longer than 5 sample steps" in notes[0] and "bridged, after 90.00 s (0.053 s)" in notes[0]
    assert "1 time gap longer than 0.07 s (after 60.00 s (0.105 s))" in notes[1] and "restarts after each" in notes[1]
    restart = t[np.searchsorted(t, 60.1)]
    assert np.array_equal(on.settling, (t < t[0] + 20.0) | ((t >= restart) & (t < restart + 20.0)))


def test_px4_online_flags_only_its_start(tmp_path):
    # sample.ulg's IMU has six gaps of 25-65 ms: each restarted the filter, and 69 % of the online rows were flagged
    # settling; bridged, only the first 20 s are (29 %), and the note names the gaps.
    out = tmp_path / "h.csv"
    r = subprocess.run([sys.executable, "-m", "ecompass", "heading", shared("px4/sample.ulg"),
                        "--filter-mode", "online",
                        "-o", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    h = np.genfromtxt(out, delimiter=",", names=True)
    flagged = h["heading_flags"] == 1
    assert 0.25 < flagged.mean() < 0.33 and np.array_equal(flagged, h["t"] < 19.95)
    note = [ln for ln in r.stderr.splitlines() if "time gap" in ln]
    assert len(note) == 1 and "6 time gaps" in note[0] and "bridged" in note[0] and "after 41.19 s (0.065 s)" in note[0]
    assert "restarts" not in note[0]


@pytest.mark.parametrize("mode", ["offline", "online"])
def test_a_bursty_log_is_bridged_only_within_the_bound_and_says_so(monkeypatch, mode):
    # Unbounded, 20 000 such rows fed the filter 609 941 rows in one run; bounded, at most 20 000 virtual rows: the
    # 338 earliest pauses (all 60 ms: equal lengths go in time order) take 338 x 59 = 19 942, the other 9661 restart.
    from ecompass.fusion import BRIDGE_MAX_EXTRA
    from synth import bursty_log, count_filter_rows

    fed = count_filter_rows(mode, monkeypatch.setattr)
    n = 20000
    t, down, mag, gyro = bursty_log(n)
    r = fuse(t, down, mag, gyro, mode=mode)
    assert BRIDGE_MAX_EXTRA == 1.0
    assert sum(fed) == n + 338 * 59 <= 2 * n and len(fed) == 9662
    note = [m for m in r.messages if "time gap" in m]
    assert len(note) == 3
    assert note[0].startswith("fusion: 338 time gaps longer than 5 sample steps (5 ms) and at most 0.07 s bridged")
    assert note[1].startswith("fusion: 9661 more time gaps of at most 0.07 s restarted after instead of bridged "
                              "(after 20.62 s (0.060 s)")
    assert ("bridging all 9999 would add 589941 filter steps to the 20000 rows" in note[1]
            and "at most 20000 are added" in note[1] and "338 bridged with 19942 steps, 9661 restarted" in note[1])
    assert note[2].startswith("fusion: the 9661 time gaps past the bound: the filter restarts after each")
    # The bridged rows' heading goes on with the turn (the field's heading is the yaw), the first restart after 20.62 s.
    early = t < 20.6
    assert np.abs(wrap180(r.heading_deg[early] - np.degrees(np.radians(20.0) * t[early]) % 360)).max() < 2.0
    if mode == "online":
        restart = t[np.searchsorted(t, 20.65)]         # the row after the pause after 20.62 s
        assert restart == pytest.approx(20.679) and np.array_equal(r.settling, (t < 20.0) | (t >= restart))


def test_bridge_within_takes_the_shortest_gaps_first():
    from ecompass.fusion import bridge_within

    t = np.arange(100) * 0.01
    after = np.array([20, 40, 60, 80])
    for i, gap in zip(after, (0.05, 0.03, 0.07, 0.03)):     # 4, 2, 6 and 2 virtual rows
        t[i:] += gap - 0.01
    assert [x.tolist() for x in bridge_within(t, 0.01, after, 14)] == [[20, 40, 60, 80], []]
    assert [x.tolist() for x in bridge_within(t, 0.01, after, 13)] == [[20, 40, 80], [60]]
    assert [x.tolist() for x in bridge_within(t, 0.01, after, 7)] == [[40, 80], [20, 60]]
    assert [x.tolist() for x in bridge_within(t, 0.01, after, 1)] == [[], [20, 40, 60, 80]]
