"""How long the online filter takes to settle after it starts: the evidence for ``ecompass.fusion.ONLINE_SETTLE_S``.

A script, not a test: ``python bench/online_settle.py [online|offline]`` (needs the ``fusion`` extra).

After a time gap the fused filter restarts, a fresh filter as at the recording's start
(:func:`ecompass.fusion.fuse`). For each BROAD trial in ``../shared/data/broad`` the filter is
started afresh every 2.5 s from 40 s (the run from that row to the end: what follows a restart
there), and its heading error against the optical reference (BROAD's metric,
:func:`ecompass.orientation_error.error_angles_deg`, the trial's one constant offset removed) is
pooled over the starts in 2 s bins of the time since the start, beside the uncut run's on the same
rows. Trial 01 is fused on the field as recorded (what ``heading``'s gyro check keeps there), 32 on
its segment calibration (``ecompass calibrate`` on the trial, written to ``build/bench/settle/``).
The span printed is the first bin from which every bin to 40 s is within 1.5 times the uncut run's
RMS over the trial's ``movement`` rows.
"""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from ecompass import calfile, fuse, pipeline
from ecompass.orientation_error import error_angles_deg
from ecompass.segment_calibration import calibrated_field

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "..", "shared", "data", "broad")
OUT = os.path.join(HERE, "..", "build", "bench", "settle")
TRIALS = ("01_undisturbed_slow_rotation_A", "32_disturbed_attached_magnet_1cm")
BINS = np.arange(0.0, 42.0, 2.0)
EVERY_S, FROM_S = 2.5, 40.0


def _load(name):
    base = os.path.join(DATA, name)
    tab = np.loadtxt(base + ".csv", delimiter=",", skiprows=1)
    gyr = np.loadtxt(base + "_gyr.csv", delimiter=",", skiprows=1)[:, 1:]
    truth = np.loadtxt(base + "_truth.csv", delimiter=",", skiprows=1)
    mag, usable = tab[:, 4:7], np.ones(len(tab), bool)
    if name.startswith("32"):
        os.makedirs(OUT, exist_ok=True)
        cal_path = os.path.join(OUT, "cal32.json")
        subprocess.run([sys.executable, "-m", "ecompass", "calibrate", base + ".csv", "-o", cal_path],
                       check=True, capture_output=True)
        norm, _, cal, _ = pipeline.load_for_heading(base + ".csv", calfile.load(cal_path))
        mag, usable, _ = calibrated_field(norm, cal)
    return tab[:, 0], -tab[:, 1:4], mag, gyr, usable, truth[:, 4:8], truth[:, 9] > 0


def _wrap(e):
    return (e + 180.0) % 360.0 - 180.0


def main(mode: str = "online") -> None:
    for name in TRIALS:
        t, down, mag, gyr, usable, ref, movement = _load(name)
        full = fuse(t, down, mag, gyr, earth="enu", mode=mode, mag_usable=usable)
        e_full = error_angles_deg(full.q, ref)[0]
        off = np.degrees(np.angle(np.nanmean(np.exp(1j * np.radians(e_full)))))
        e_full = _wrap(e_full - off)
        normal = float(np.sqrt(np.nanmean(e_full[movement] ** 2)))
        nb = len(BINS) - 1
        sq_cut, sq_full, count, worst = np.zeros(nb), np.zeros(nb), np.zeros(nb), np.zeros(nb)
        starts = np.arange(FROM_S, t[-1] - 70.0, EVERY_S)
        for t0 in starts:
            s = slice(int(np.searchsorted(t, t0)), None)
            cut = fuse(t[s], down[s], mag[s], gyr[s], earth="enu", mode=mode, mag_usable=usable[s])
            e = _wrap(error_angles_deg(cut.q, ref[s])[0] - off)
            b = np.digitize(t[s] - t[s][0], BINS) - 1
            ok = np.isfinite(e) & np.isfinite(e_full[s]) & (b >= 0) & (b < nb)
            sq_cut += np.bincount(b[ok], e[ok] ** 2, nb)
            sq_full += np.bincount(b[ok], e_full[s][ok] ** 2, nb)
            n = np.bincount(b[ok], minlength=nb)
            count += n
            per = np.sqrt(np.bincount(b[ok], e[ok] ** 2, nb) / np.maximum(n, 1))
            worst = np.maximum(worst, per)
        rms_cut, rms_full = np.sqrt(sq_cut / count), np.sqrt(sq_full / count)
        print(f"{name} ({mode}): {len(starts)} starts every {EVERY_S} s from {FROM_S:.0f} s; uncut RMS over the "
              f"movement {normal:.2f} deg")
        print("  since start   started  uncut(same rows)  worst start")
        for j in range(nb):
            since = f"  {BINS[j]:4.0f}-{BINS[j + 1]:.0f} s".ljust(14)
            print(f"{since}{rms_cut[j]:6.2f}  {rms_full[j]:6.2f}  {worst[j]:6.2f}")
        bad = np.flatnonzero(rms_cut > 1.5 * normal)
        print(f"  within 1.5 x {normal:.2f} deg from {BINS[bad[-1] + 1] if bad.size else 0.0:.0f} s on")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "online")
