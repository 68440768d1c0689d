"""Bridge or restart after a time gap: the evidence for ``ecompass.fusion.BRIDGE_MAX_S``.

A script, not a test: ``python bench/fusion_gaps.py [offline|online|both]`` (needs the ``fusion`` extra).

For each BROAD trial in ``../shared/data/broad`` (01 on the field as recorded, 32 on its segment
calibration, as ``bench/online_settle.py`` loads them) gaps of each length are cut out at several
places in the movement (01: from 50, 72, 94, 116 and 138 s; 32: from 45, 67, 89 and 111 s; 22 s apart,
all in one run), and the cut recording is fused twice: restarted after every gap (``bridge_s=0``, the
filter before bridging) and bridged across every gap (``bridge_s=inf``: the filter steps on through the
gap at its own rate with the gyro rate interpolated, :func:`ecompass.fusion.bridge`). Each is scored
with BROAD's heading error against the optical reference (:func:`ecompass.orientation_error.error_angles_deg`,
the trial's one constant offset, taken from the uncut run, removed), RMS pooled over the places on the
rows of the ``WINDOW_S`` after each gap (offline 10 s, online 20 s: ``ONLINE_SETTLE_S``), beside the
uncut run on the same rows; and over the first 2 s after each gap.
"""
from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from online_settle import TRIALS, _load, _wrap  # noqa: E402

from ecompass import fuse  # noqa: E402
from ecompass.orientation_error import error_angles_deg  # noqa: E402

LENGTHS_S = (0.02, 0.05, 0.06, 0.07, 0.08, 0.09, 0.1, 0.25, 0.5, 1.0, 2.0)
PLACES_S = {"01": (50.0, 72.0, 94.0, 116.0, 138.0), "32": (45.0, 67.0, 89.0, 111.0)}
WINDOW_S = {"offline": 10.0, "online": 20.0}
FIRST_S = 2.0


def _rms(e):
    return float(np.sqrt(np.nanmean(e ** 2)))


def measure(name, data, mode, lengths=LENGTHS_S):
    """Rows ``(length, restart, bridge, uncut, restart_first, bridge_first, uncut_first)``: RMS degrees."""
    t, down, mag, gyr, usable, ref = data
    full = fuse(t, down, mag, gyr, earth="enu", mode=mode, mag_usable=usable)
    e_full = error_angles_deg(full.q, ref)[0]
    off = np.degrees(np.angle(np.nanmean(np.exp(1j * np.radians(e_full)))))
    e_full = _wrap(e_full - off)
    rows = []
    for length in lengths:
        keep = np.ones(len(t), bool)
        for p in PLACES_S[name[:2]]:
            keep &= ~((t >= p) & (t < p + length))
        k = np.flatnonzero(keep)
        tk = t[k]
        win = np.zeros(len(k), bool)
        first = np.zeros(len(k), bool)
        for p in PLACES_S[name[:2]]:
            since = tk - (p + length)
            win |= (since >= 0) & (since < WINDOW_S[mode])
            first |= (since >= 0) & (since < FIRST_S)
        got = []
        for bridge_s in (0.0, np.inf):
            r = fuse(tk, down[k], mag[k], gyr[k], earth="enu", mode=mode, mag_usable=usable[k], bridge_s=bridge_s)
            assert len([m for m in r.messages if "time gap" in m]) >= 1
            got.append(_wrap(error_angles_deg(r.q, ref[k])[0] - off))
        ef = e_full[k]
        rows.append((length, _rms(got[0][win]), _rms(got[1][win]), _rms(ef[win]),
                     _rms(got[0][first]), _rms(got[1][first]), _rms(ef[first])))
    return rows


def main(which: str = "both") -> None:
    modes = ("offline", "online") if which == "both" else (which,)
    for name in TRIALS:
        t, down, mag, gyr, usable, ref, _ = _load(name)
        for mode in modes:
            rows = measure(name, (t, down, mag, gyr, usable, ref), mode)
            print(f"{name} ({mode}): gaps from {', '.join(f'{p:.0f}' for p in PLACES_S[name[:2]])} s; heading RMS "
                  f"deg over the {WINDOW_S[mode]:.0f} s after each gap (and its first {FIRST_S:.0f} s)")
            print("  gap s   restart  bridge  uncut   | first: restart  bridge  uncut")
            for r in rows:
                print(f"  {r[0]:5.2f}  {r[1]:7.2f} {r[2]:7.2f} {r[3]:6.2f}   |        "
                      f"{r[4]:7.2f} {r[5]:7.2f} {r[6]:6.2f}")
            sys.stdout.flush()


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "both")
