"""Rows missing from a fused recording: the filter restarts after a time gap instead of stepping over it.

VQF steps by the median interval, so across a gap it integrates one step of gyro for the whole time
without rows. On BROAD 01 with 2 s cut out, that left the offline heading 9-15 deg off in the seconds after
each gap; restarted after it, the heading is as good as on the uncut recording.
"""
import subprocess
import sys

import numpy as np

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
    # The causal filter starts afresh after a restart: on BROAD 01 cut for 10 s, 3.2 deg RMS off the uncut
    # run in the first second and 1.3 deg at 20-30 s (ecompass.fusion.ONLINE_SETTLE_S). The note said only
    # that it restarts.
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
