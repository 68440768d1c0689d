"""Gyro-aided orientation: VQF fed with ecompass's normalised, calibrated sensors.

VQF (Laidig and Seel, *Information Fusion* 91:187-204, 2023; the ``vqf``
package, MIT) is the filter. What this module adds is what VQF assumes:
body axes, units and signs already normalised, a calibrated magnetometer
(per distortion segment, done by the caller), magnetometer samples given
only where they are new (mixed-rate logs run at the IMU rate), samples
without a usable calibration withheld, and disturbance flags from the
calibration's own field strength and inclination next to VQF's rejection.

``offline`` (the default for files) runs ``vqf.offlineVQF``, forward and
backward over the whole recording; ``online`` runs the causal ``vqf.VQF``
(what a stream needs, see :class:`OnlineFusion`).

Outputs are body-to-earth Hamilton quaternions, scalar first
(:mod:`ecompass.quaternion`), in NED or ENU.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import quaternion as quat
from .conventions import STANDARD_GRAVITY, Frame
from .errors import UserError
from .heading import heading_deg as static_heading_deg
from .heading import roll_pitch_deg
from .median import median
from .recording import GAP_STEPS, gaps  # noqa: F401 (GAP_STEPS: fusion's restart bar)
from .rows import row_finite

#: A magnetometer sample is disturbed when ``|m|`` is this fraction away from the
#: calibration's field strength (the same default as VQF's ``magNormTh``) ...
NORM_TOLERANCE = 0.10
#: ... or its dip angle this far (degrees) from the inclination (VQF's ``magDipTh``).
DIP_TOLERANCE_DEG = 10.0
#: Shortest disturbed span reported on its own, seconds (shorter gaps are merged).
MERGE_GAP_S = 0.25
MODES = ("offline", "online")


def _vqf():
    try:
        import vqf
    except ImportError:
        raise UserError("--fusion vqf needs the vqf package; pip install 'ecompass[fusion]' "
                        "(or use --fusion off for the per-sample heading)") from None
    return vqf


@dataclass
class FusionResult:
    """Fused orientation at the recording's rows.

    Attributes
    ----------
    t : numpy.ndarray, shape (N,)
        Seconds.
    roll_deg, pitch_deg, heading_deg : numpy.ndarray, shape (N,)
        Degrees; heading of body +x clockwise from magnetic north, [0, 360).
    q : numpy.ndarray, shape (N, 4)
        Body-to-earth quaternion, Hamilton, scalar first, in ``earth``.
    mag_disturbed : numpy.ndarray of bool, shape (N,)
        Magnetometer judged disturbed: ``own_disturbed | vqf_disturbed | ~mag_usable``.
    own_disturbed : numpy.ndarray of bool
        ``|m|`` or the dip angle outside the tolerances around the reference field.
    vqf_disturbed : numpy.ndarray of bool
        VQF's magnetic disturbance detection state.
    mag_usable : numpy.ndarray of bool
        Samples whose magnetometer had a calibration and was given to the filter.
    static_heading_deg : numpy.ndarray, shape (N,)
        The per-sample (accelerometer + magnetometer) heading of the same
        calibrated samples, for comparison.
    field_ref_g, inclination_ref_deg : float
        Reference field strength (Gauss) and inclination (degrees, down positive)
        the own disturbance test used, and where each came from (``references``).
    earth : str
    method : str
        ``vqf-offline`` or ``vqf-online``.
    rate_hz : float
        Rate the filter ran at.
    gyro_bias : numpy.ndarray, shape (N, 3)
        VQF's gyro bias estimate, rad/s.
    messages : list of str
    settling : numpy.ndarray of bool, shape (N,), or None
        Online: rows less than :data:`ONLINE_SETTLE_S` after the filter's start or a restart after a
        gap (:func:`settling_rows`); None offline.
    """

    t: np.ndarray
    roll_deg: np.ndarray
    pitch_deg: np.ndarray
    heading_deg: np.ndarray
    q: np.ndarray
    mag_disturbed: np.ndarray
    own_disturbed: np.ndarray
    vqf_disturbed: np.ndarray
    mag_usable: np.ndarray
    static_heading_deg: np.ndarray
    field_ref_g: float
    inclination_ref_deg: float
    earth: str
    method: str
    rate_hz: float
    gyro_bias: np.ndarray
    references: dict = field(default_factory=dict)
    messages: list = field(default_factory=list)
    settling: np.ndarray | None = None

    @property
    def unusable(self) -> int:
        """Rows without a heading (NaN)."""
        return int((~np.isfinite(self.heading_deg)).sum())

    @property
    def disturbed_fraction(self) -> float:
        return float(np.mean(self.mag_disturbed)) if len(self.t) else 0.0

    def disturbed_spans(self) -> list:
        """``[(t_start, t_end), ...]`` seconds of the disturbed runs (gaps < MERGE_GAP_S merged)."""
        return spans(self.t, self.mag_disturbed)

    def columns(self) -> dict:
        """The ``heading`` output columns, in order."""
        return {"t": self.t, "roll_deg": self.roll_deg, "pitch_deg": self.pitch_deg,
                "heading_deg": self.heading_deg, "qw": self.q[:, 0], "qx": self.q[:, 1],
                "qy": self.q[:, 2], "qz": self.q[:, 3], "mag_disturbed": self.mag_disturbed.astype(float)}


def spans(t: np.ndarray, flag: np.ndarray, merge_gap_s: float = MERGE_GAP_S) -> list:
    """Time spans ``[(t0, t1), ...]`` (seconds) where ``flag`` is true, merging gaps shorter than ``merge_gap_s``."""
    flag = np.asarray(flag, bool)
    if not flag.any():
        return []
    d = np.diff(np.concatenate([[0], flag.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    t = np.asarray(t)
    # A run joins the one before it when the gap from that run's last sample is short
    # (whole arrays: a disturbed log has ~10^5 runs per 10^6 rows). A NaN time does not join.
    joins = np.zeros(len(starts), bool)
    joins[1:] = (t[starts[1:]] - t[stops[:-1]]) < merge_gap_s
    first = np.flatnonzero(~joins)
    last = np.append(first[1:] - 1, len(starts) - 1)
    return [(float(a), float(b)) for a, b in zip(t[starts[first]], t[stops[last]])]


def span_list(sp: list, most: int = 4) -> str:
    """``12.0-14.5 s, 20.1-20.3 s and 3 more``: the first ``most`` of :func:`spans`' ``(t0, t1)`` (seconds)."""
    return (", ".join(f"{a:.1f}-{b:.1f} s" for a, b in sp[:most])
            + (f" and {len(sp) - most} more" if len(sp) > most else ""))


def dip_deg(down_unit: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """Dip angle of the field below the horizontal, degrees (positive down).

    Parameters
    ----------
    down_unit : numpy.ndarray, shape (N, 3)
        Unit gravity direction, body axes.
    mag : numpy.ndarray, shape (N, 3)
        Field, body axes, any unit.
    """
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.einsum("ij,ij->i", down_unit, mag) / np.sqrt(np.einsum("ij,ij->i", mag, mag))
    return np.degrees(np.arcsin(np.clip(s, -1.0, 1.0)))


#: Rows per block of :func:`dip_of_rows_deg`: its work arrays stay in cache.
DIP_BLOCK = 16384


def dip_of_rows_deg(down: np.ndarray, down_norm: np.ndarray, mag: np.ndarray) -> np.ndarray:
    """``dip_deg(down / down_norm[:, None], mag)``, the same bits, block by block in reused work arrays.

    The same operations on each row as the whole-array expression, without its (N, 3) and (N,)
    temporaries (each a fresh allocation whose pages the kernel maps on first touch).

    Parameters
    ----------
    down : numpy.ndarray, shape (N, 3)
        Gravity direction, body axes, any scale (g).
    down_norm : numpy.ndarray, shape (N,)
        Its row norms (g).
    mag : numpy.ndarray, shape (N, 3)
        Field, body axes, any unit.

    Returns
    -------
    numpy.ndarray, shape (N,)
        Degrees, positive down; NaN where undefined.
    """
    n = len(down)
    out = np.empty(n)
    k0 = min(n, DIP_BLOCK)
    u, s, r = np.empty((k0, 3)), np.empty(k0), np.empty(k0)
    with np.errstate(invalid="ignore", divide="ignore"):
        for a in range(0, n, DIP_BLOCK):
            b = min(n, a + DIP_BLOCK)
            k = b - a
            m = mag[a:b]
            np.divide(down[a:b], down_norm[a:b, None], out=u[:k])
            np.einsum("ij,ij->i", u[:k], m, out=s[:k])
            np.einsum("ij,ij->i", m, m, out=r[:k])
            np.sqrt(r[:k], out=r[:k])
            np.divide(s[:k], r[:k], out=s[:k])
            np.clip(s[:k], -1.0, 1.0, out=s[:k])
            np.arcsin(s[:k], out=s[:k])
            np.degrees(s[:k], out=out[a:b])
    return out


def sample_time(t: np.ndarray, what: str = "the data") -> float:
    """The sampling interval of ``t`` (median step, seconds); refuses non-increasing time."""
    dt = np.diff(np.asarray(t, float))
    dt = dt[np.isfinite(dt)]
    step = median(dt, overwrite=True) if dt.size else float("nan")     # dt is this function's own copy
    if not step > 0:
        raise UserError(f"{what}: the time column does not increase; fusion needs time stamps "
                        "(seconds) on every row")
    return step


def _clean(x: np.ndarray, finite: np.ndarray | None = None) -> np.ndarray:
    """``x`` as contiguous float rows with every row holding a NaN or inf set to zero; ``x`` itself (not a
    copy) when it is already that: VQF only reads its inputs. ``finite``: ``row_finite(x)``, when the
    caller has it."""
    # VQF skips an all-zero accelerometer or magnetometer sample; NaN would poison its state.
    x = np.asarray(x, float)
    bad = ~(row_finite(x) if finite is None else finite)
    if bad.any():
        x = x.copy()
        x[bad] = 0.0
    return np.ascontiguousarray(x)


def _specific_force(down: np.ndarray) -> np.ndarray:
    """``_clean(-down * STANDARD_GRAVITY)`` (m/s^2, rows with a non-finite value zeroed), in one C pass
    where it is built: ``x * -G`` is ``-x * G`` to the bit, and a block mean of one row divides by 1."""
    from . import compiled

    k = compiled.kernel("ecompass_block_means")
    if k is None or down.ndim != 2 or down.shape[1] != 3:
        return _clean(-down * STANDARD_GRAVITY)
    x = np.ascontiguousarray(down, float)
    out = np.empty(x.shape)
    k(len(x), 1, compiled.address(x), -STANDARD_GRAVITY, compiled.address(out))
    return out


def gap_starts(t: np.ndarray, ts: float) -> np.ndarray:
    """Rows that follow a gap: more than :data:`GAP_STEPS` times ``ts`` (seconds) after the row before
    (the restarts of :func:`ecompass.recording.gaps`, the one gap detector)."""
    return gaps(t, ts).restarts


#: Longest time gap, seconds, the filter is carried across (:func:`bridge`) instead of restarted after.
#: Measured on BROAD (``bench/fusion_gaps.py``: gaps cut at 4-5 places 22 s apart in the movement, 01 on the
#: field as recorded, 32 on its segment calibration), heading RMS over the 10 s (offline) / 20 s (online)
#: after each gap, restart -> bridge (uncut on the same rows): offline 01 1.58 -> 1.22 (1.23) at 0.02 s,
#: 1.58 -> 1.21 at 0.05, 1.57 -> 1.27 at 0.07, 1.55 -> 1.42 at 0.1, 1.58 -> 2.42 at 0.25; offline 32 1.82 ->
#: 0.67 (0.67) at 0.02 s, 1.88 -> 0.71 at 0.07, 1.85 -> 1.49 at 0.25, 1.94 -> 3.31 at 0.5; online 01 2.25 ->
#: 1.05 (1.06) at 0.02 s, 2.20 -> 1.41 at 0.07, 2.06 -> 1.77 at 0.08, 1.87 -> 2.10 at 0.09; online 32 6.70 ->
#: 0.78 (0.77) at 0.02 s, 7.73 -> 0.71 at 0.07, 7.21 -> 4.25 at 0.5, 4.34 -> 14.68 at 1 s. Bridging is as good
#: or better up to 0.08 s in all four (online 01 the first to lose, at 0.09 s); at 0.08 s its rows online on
#: 01 are 1.64 times the uncut run's movement RMS (1.08 deg), past the 1.5 that ONLINE_SETTLE_S is measured
#: against, at 0.07 s 1.31 times: so 0.07 s, and a bridged gap's rows are not flagged settling.
BRIDGE_MAX_S = 0.07
#: Most virtual rows :func:`bridge` adds, as a multiple of the filter's own rows; the gaps past it restart instead.
#: Each virtual row costs what a recorded one does (the filter's input, state and output arrays): a log that
#: arrives in bursts (1 kHz in pairs, a 60 ms pause after each, ``bench/fusion_bursty.py``) would feed the
#: filter 30.5 rows per recorded row, 10^6 rows offline 47 s and a 9.3 GB resident peak, unbounded; at 1.0 the
#: filter's input at most doubles (7 s, 1.6 GB, most of it the 483 051 runs between the restarts; the same
#: rows without pauses: 1.5 s, 0.38 GB). A recording with a few short gaps (the PX4 sample: 6 gaps, 47 virtual rows
#: for its 17 070 IMU rows) stays far under it.
BRIDGE_MAX_EXTRA = 1.0


def _virtual_rows(dt: np.ndarray, ts: float) -> np.ndarray:
    """Virtual rows :func:`bridge` fills into gaps of ``dt`` seconds at the step ``ts`` (seconds):
    ``round(dt / ts) - 1``, at least 1."""
    return np.maximum(np.rint(dt / ts).astype(np.intp) - 1, 1)


def bridge_within(t: np.ndarray, ts: float, after: np.ndarray, max_rows: int):
    """The gaps before rows ``after`` that :func:`bridge` fills with at most ``max_rows`` virtual rows, shortest first.

    Shortest first bridges the most gaps for the rows, and the shorter a gap the closer to the uncut heading its
    bridge is (``bench/fusion_gaps.py``).

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        The filter's row times, seconds.
    ts : float
        Its step, seconds.
    after : numpy.ndarray of int
        Rows that follow a gap short enough to bridge (sorted).
    max_rows : int
        Most virtual rows in all.

    Returns
    -------
    bridged, over : numpy.ndarray of int
        The rows of ``after`` to bridge and those past the bound (both sorted).
    """
    after = np.asarray(after, np.intp)
    nv = _virtual_rows(t[after] - t[after - 1], ts)
    if int(nv.sum()) <= max_rows:
        return after, after[:0]
    order = np.argsort(nv, kind="stable")      # equal lengths: the earlier gap first
    keep = np.zeros(len(after), bool)
    keep[order[np.cumsum(nv[order]) <= max_rows]] = True
    return after[keep], after[~keep]


def bridge(t: np.ndarray, ts: float, after: np.ndarray, gyr: np.ndarray, acc: np.ndarray, mag: np.ndarray,
           interp_mag: bool = False):
    """The filter's rows with virtual rows at its own step ``ts`` filled into the gaps before rows ``after``.

    A gap of ``dt`` seconds before row ``i`` gets ``round(dt / ts) - 1`` virtual rows: the gyro rate on them
    is interpolated linearly between rows ``i - 1`` and ``i`` and scaled so the virtual steps span
    ``dt - ts`` (row ``i``'s own step the last ``ts``), so the filter integrates the gap's rotation (as
    well as two readings tell it: the error grows with the gap, hence :data:`BRIDGE_MAX_S`). The
    accelerometer is zero there (VQF's updates skip a zero sample; ``offlineVQF``'s low-pass of the
    inertial acceleration takes it as a zero, a shorter vector in the same direction); the magnetometer
    too (``interp_mag`` False: the causal filter skips it) or interpolated between the rows either side
    (``interp_mag``: ``offlineVQF`` reads every row's field, and a zero one would pull the heading to the
    gyro's).

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        The filter's row times, seconds.
    ts : float
        Its step, seconds.
    after : numpy.ndarray of int
        Rows that follow a gap to bridge (sorted).
    gyr, acc, mag : numpy.ndarray, shape (N, 3)
        rad/s, m/s^2, Gauss.
    interp_mag : bool

    Returns
    -------
    gyr, acc, mag : numpy.ndarray, shape (M, 3)
        With the virtual rows.
    real : numpy.ndarray of int, shape (N,)
        Where each row went.
    """
    after = np.asarray(after, np.intp)
    dt = t[after] - t[after - 1]
    nv = _virtual_rows(dt, ts)
    # Row i moves down by the virtual rows of every bridged gap at or before it.
    shift = np.zeros(len(t) + 1, np.intp)
    np.add.at(shift, after, nv)
    real = np.arange(len(t)) + np.cumsum(shift[:-1])
    m = len(t) + int(nv.sum())
    virt = np.ones(m, bool)
    virt[real] = False
    vi = np.flatnonzero(virt)
    # Each virtual row's gap and its place in it, j = 1..nv.
    g = np.repeat(np.arange(len(after)), nv)
    j = vi - real[after - 1][g]
    frac = (j / (nv + 1.0)[g])[:, None]
    a, b = after[g] - 1, after[g]
    scale = ((dt - ts) / (nv * ts))[g][:, None]
    out = []
    for x, fill in ((gyr, "gyro"), (acc, "zero"), (mag, "interp" if interp_mag else "zero")):
        y = np.empty((m, 3))
        y[real] = x
        if fill == "zero":
            y[vi] = 0.0
        else:
            y[vi] = x[a] + frac * (x[b] - x[a])
            if fill == "gyro":
                y[vi] *= scale
        out.append(y)
    return out[0], out[1], out[2], real


def _runs(n: int, starts: np.ndarray) -> list:
    """Slices of the runs of rows between the gaps (``starts``: the rows after each gap)."""
    edges = [0, *(int(i) for i in starts), n]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


#: Seconds the causal filter takes to settle after it starts (the recording's start, or a restart after a
#: gap: a fresh filter either way). Measured on BROAD with the online filter started afresh every 2.5 s
#: from 40 s (01: 36 starts, field as recorded; 32: 23, its segment calibration) against the uncut run
#: and the optical reference, RMS over the starts in 2 s bins: 4.0 / 9.9 deg in the first 2 s (worst start
#: 7.2 / 22.5), 1.53 / 2.47 at 8-10 s, 1.09 / 1.50 at 14-16 s, then 0.78-1.04 / 1.01-1.18 from 16 s to 40 s,
#: within 1.5 times the uncut run's RMS over the movement (1.08 / 0.81 deg) from 8 s (01) and 16 s (32)
#: on. Rounded up to 20 s for the 2 s bins and the two trials. VQF's own rejection (mag_disturbed) covers
#: only the first 4-6 s of it (until it accepts a field reference).
ONLINE_SETTLE_S = 20.0


def settling_rows(t: np.ndarray, t_filter: np.ndarray, starts: np.ndarray,
                  settle_s: float = ONLINE_SETTLE_S) -> np.ndarray:
    """Rows of ``t`` less than ``settle_s`` after the start of the filter run they fall in.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Times of the output rows, seconds (sorted).
    t_filter : numpy.ndarray, shape (M,)
        Times of the rows the filter ran on (the same as ``t``, or the IMU's), seconds.
    starts : numpy.ndarray of int
        Rows of ``t_filter`` where the filter restarts (:func:`gap_starts`); it also starts at row 0.
    settle_s : float
        Seconds.

    Returns
    -------
    numpy.ndarray of bool, shape (N,)
    """
    t = np.asarray(t, float)
    if len(t_filter) == 0:
        return np.zeros(len(t), bool)
    r0 = np.asarray(t_filter, float)[np.concatenate([[0], np.asarray(starts, np.intp)])]
    k = np.searchsorted(r0, t, side="right") - 1
    # A row before the filter's first one (none in practice) has had no time to settle either.
    return (k < 0) | (t - r0[np.maximum(k, 0)] < settle_s)


def _gap_list(t: np.ndarray, rows: np.ndarray, most: int = 8) -> str:
    """``after 12.34 s (0.065 s), ...``: where the gaps before ``rows`` start and how long they are."""
    dt = t[rows] - t[rows - 1]
    items = [f"after {t[i - 1]:.2f} s ({d:.3f} s)" for i, d in zip(rows[:most], dt[:most])]
    return ", ".join(items) + (f" and {len(rows) - most} more" if len(rows) > most else "")


def _gap_note(t: np.ndarray, starts: np.ndarray, ts: float, mode: str = "offline",
              bridged: np.ndarray | None = None, bridge_s: float = BRIDGE_MAX_S,
              over: np.ndarray | None = None, max_rows: int = 0) -> list:
    """The notes on the gaps: those bridged (``bridged``, rows after each) and those restarted after (``starts``),
    of which ``over`` were short enough to bridge but past the bound of ``max_rows`` virtual rows."""
    notes = []
    over = np.zeros(0, np.intp) if over is None else over
    if bridged is not None and bridged.size:
        notes.append(
            f"fusion: {len(bridged)} time gap{'s' if len(bridged) > 1 else ''} longer than {GAP_STEPS:.0f} sample "
            f"steps ({1000 * GAP_STEPS * ts:.0f} ms) and at most {bridge_s:g} s bridged, {_gap_list(t, bridged)}: the "
            "filter steps on through each at its own rate with the gyro rate interpolated across it (no accelerometer "
            "or magnetometer there), so the gap's rotation is integrated and the heading goes on (BROAD with gaps "
            "cut: as close to the uncut heading as a restart or closer, up to this length)")
    if over.size:
        nb = 0 if bridged is None else len(bridged)
        used = int(_virtual_rows(t[bridged] - t[bridged - 1], ts).sum()) if nb else 0
        want = used + int(_virtual_rows(t[over] - t[over - 1], ts).sum())
        notes.append(
            f"fusion: {len(over)} more time gap{'s' if len(over) > 1 else ''} of at most {bridge_s:g} s restarted "
            f"after instead of bridged ({_gap_list(t, over)}): bridging all {nb + len(over)} would add {want} filter "
            f"steps to the {len(t)} rows, and each costs the memory and time of a row, so at most {max_rows} are "
            f"added ({BRIDGE_MAX_EXTRA:g} x the rows, BRIDGE_MAX_EXTRA), the shortest gaps first: {nb} bridged "
            f"with {used} steps, {len(over)} restarted")
    if not starts.size:
        return notes
    long = np.setdiff1d(starts, over, assume_unique=True) if over.size else starts
    dt = t[starts] - t[starts - 1]
    k = int(np.argmax(dt))
    settle = "" if mode != "online" else (
        f"; online, the heading after each restart starts afresh from the magnetometer and settles over about "
        f"{ONLINE_SETTLE_S:.0f} s: on BROAD 4-10 deg RMS off in the first 2 s (22 at worst) and 1.5-2.5 deg at "
        f"8-10 s, as from {t[starts[0]]:.2f} s to {t[starts[0]] + ONLINE_SETTLE_S:.2f} s; heading_flags marks "
        "those rows (--filter-mode offline filters each run backward too)")
    if over.size:
        longer = (f"the {len(over)} time gap{'s' if len(over) > 1 else ''} past the bound" if not long.size else
                  f"{len(long)} time gap{'s' if len(long) > 1 else ''} longer than {bridge_s:g} s "
                  f"({_gap_list(t, long)}) and the {len(over)} past the bound")
    elif notes:
        longer = (f"{len(starts)} time gap{'s' if len(starts) > 1 else ''} longer than {bridge_s:g} s "
                  f"({_gap_list(t, starts)})")
    else:
        longer = (f"{len(starts)} time gap{'s' if len(starts) > 1 else ''} longer than {GAP_STEPS:.0f} sample steps "
                  f"({1000 * GAP_STEPS * ts:.0f} ms; the longest {dt[k]:.3f} s, after {t[starts[k] - 1]:.2f} s)")
    notes.append(f"fusion: {longer}: the filter restarts after each (it steps by the median interval, so across a "
                 "gap it would not turn the gyro for the time without rows; offline, each run is filtered forward "
                 "and backward on its own)" + settle)
    return notes


_DEG = 180.0 / np.pi
#: Rows per block of the per-row outputs: each temporary stays in cache (and below the allocator's
#: mmap threshold) instead of being a fresh array of the whole recording.
BLOCK_ROWS = 8192


def _attitude(q_enu: np.ndarray, mag: np.ndarray, earth: str, frame: str):
    """Per-row outputs of the filter's quaternions, block by block (every step is row by row, so the
    blocks give the whole arrays' bits).

    Parameters
    ----------
    q_enu : numpy.ndarray, shape (N, 4)
        Body-to-ENU quaternions (VQF's), scalar first.
    mag : numpy.ndarray, shape (N, 3)
        Calibrated field, body axes, Gauss.
    earth : {"ned", "enu"}
    frame : {"z-down", "z-up"}

    Returns
    -------
    q : numpy.ndarray, shape (N, 4)
        Body-to-earth quaternions in ``earth``, ``w >= 0``.
    roll, pitch, heading : numpy.ndarray, shape (N,)
        Degrees.
    norm_m : numpy.ndarray, shape (N,)
        ``|m|``, Gauss.
    dips : numpy.ndarray, shape (N,)
        Dip of the field below the filter's horizontal, degrees.
    """
    from . import compiled

    q_enu = np.asarray(q_enu, float)
    n = len(q_enu)
    q = np.empty((n, 4))
    roll, pitch, head, norm_m, dips = (np.empty(n) for _ in range(5))
    k_args, k_finish = compiled.kernel("ecompass_fused_attitude_args"), compiled.kernel("ecompass_fused_attitude_finish")
    if k_args is not None and k_finish is not None and q_enu.ndim == 2 and q_enu.shape[1] == 4 and n:
        _attitude_compiled(k_args, k_finish, np.ascontiguousarray(q_enu), np.asarray(mag, float), earth, frame,
                           q, roll, pitch, head, norm_m, dips)
        return q, roll, pitch, head, norm_m, dips
    for i in range(0, n, BLOCK_ROWS):
        s = slice(i, i + BLOCK_ROWS)
        qb = quat.to_earth(q_enu[s], earth)
        q[s] = qb
        d_body = quat.down_in_body(qb, earth)
        roll[s], pitch[s] = roll_pitch_deg(d_body, frame)
        head[s] = quat.heading_deg(qb, earth)
        m = mag[s]
        norm_m[s] = np.sqrt(np.einsum("ij,ij->i", m, m))
        dips[s] = dip_deg(d_body, m)
    return q, roll, pitch, head, norm_m, dips


def _attitude_compiled(k_args, k_finish, q_enu, mag, earth, frame, q, roll, pitch, head, norm_m, dips):
    """:func:`_attitude`'s blocks with their row algebra in two C passes around numpy's arctan2/arcsin
    (numpy's are SVML's on x86-64, so they stay numpy's) and the dip's einsums: the same bits."""
    from .compiled import address as a
    from .heading import MIN_HORIZONTAL

    n = len(q_enu)
    k0 = min(n, BLOCK_ROWS)
    d_body = np.empty((k0, 3))
    hy, hx, pa, ry, rx = np.empty((5, k0))
    hok = np.empty(k0, bool)
    ned, z_sign = int(earth == "ned"), 1.0 if Frame(frame) == Frame.Z_DOWN else -1.0
    # Addresses once (each lookup builds the array interface): the blocks add their offsets.
    work = [a(x) for x in (d_body, hy, hx, hok, pa, ry, rx)]
    qe_a, q_a, rot_a = a(q_enu), a(q), a(quat.ENU_TO_NED)
    out_a = [a(x) for x in (head, roll, pitch, dips)]
    hok_a = work[3]
    for i in range(0, n, BLOCK_ROWS):
        k = min(BLOCK_ROWS, n - i)
        s = slice(i, i + k)
        k_args(k, qe_a + 32 * i, rot_a, ned, z_sign, MIN_HORIZONTAL, q_a + 32 * i, *work)
        np.arctan2(hy[:k], hx[:k], out=head[s])
        np.arcsin(pa[:k], out=pitch[s])
        np.arctan2(ry[:k], rx[:k], out=roll[s])
        m = mag[s]
        nm = norm_m[s]
        np.sqrt(np.einsum("ij,ij->i", m, m), out=nm)
        with np.errstate(invalid="ignore", divide="ignore"):
            dp = np.divide(np.einsum("ij,ij->i", d_body[:k], m), nm, out=dips[s])
        np.arcsin(np.clip(dp, -1.0, 1.0, out=dp), out=dp)
        k_finish(k, _DEG, hok_a, *(x + 8 * i for x in out_a))


def fuse(t, down, mag, gyro, *, earth: str = "ned", mode: str = "offline", frame: str = "z-down",
         field_strength: float | None = None, inclination_deg: float | None = None,
         mag_usable=None, imu=None, params: dict | None = None,
         inclination_source: str = "given", time_step: float | None = None,
         bridge_s: float = BRIDGE_MAX_S) -> FusionResult:
    """Fuse gyro, accelerometer and calibrated magnetometer with VQF.

    Parameters
    ----------
    t : numpy.ndarray, shape (N,)
        Times of the magnetometer rows, seconds.
    down : numpy.ndarray, shape (N, 3)
        Gravity direction in body axes (the accelerometer with its sign made
        "down"), g.
    mag : numpy.ndarray, shape (N, 3)
        *Calibrated* field in body axes, Gauss.
    gyro : numpy.ndarray, shape (N, 3) or None
        Body rates in rad/s, same rows (ignored when ``imu`` is given).
    earth : {"ned", "enu"}
        Earth frame of the output quaternion.
    mode : {"offline", "online"}
        ``vqf.offlineVQF`` (forward and backward) or the causal ``vqf.VQF``.
    frame : {"z-down", "z-up"}
        Which way body z points when level (roll and pitch only).
    field_strength : float, optional
        Reference field strength, Gauss (the calibration's); default the
        median ``|m|`` of the usable samples.
    inclination_deg : float, optional
        Reference inclination, degrees, positive down; default the median dip.
    inclination_source : str
        Where ``inclination_deg`` came from, for the notes (``calibration``,
        ``World Magnetic Model at --location``).
    mag_usable : numpy.ndarray of bool, shape (N,), optional
        False where the magnetometer has no usable calibration: those samples
        are flagged disturbed; the online filter does not get them, the
        offline one gets them as given (pass the raw field there) for its own
        disturbance rejection, since ``offlineVQF`` has no way to skip a sample.
    imu : tuple (t_imu, down_imu, gyro_imu), optional
        The IMU at its own rate (seconds; g, gravity direction; rad/s), body
        axes. The filter then runs at this rate and gets each magnetometer
        sample once, at the first IMU sample not before it.
    params : dict, optional
        VQF parameters to override (``tauMag`` is in seconds of magnetometer time).
    time_step : float, optional
        :func:`sample_time` of ``t`` (seconds), when the caller has it already.
    bridge_s : float
        Longest time gap (seconds) the filter is carried across with the gyro (:func:`bridge`); it
        restarts after longer ones (0: after every gap).

    Returns
    -------
    FusionResult
    """
    if earth not in quat.EARTH_FRAMES:
        raise UserError(f"--earth {earth!r}: use ned or enu")
    if mode not in MODES:
        raise ValueError(f"mode {mode!r}: use offline or online")
    vqf = _vqf()
    t = np.asarray(t, float)
    down = np.asarray(down, float)
    mag = np.asarray(mag, float)
    n = len(t)
    usable = np.ones(n, bool) if mag_usable is None else np.asarray(mag_usable, bool).copy()
    finite = row_finite(mag)
    with np.errstate(invalid="ignore"):
        # Column by column: np.any over a short last axis costs several times more.
        usable &= finite & ((mag[:, 0] != 0) | (mag[:, 1] != 0) | (mag[:, 2] != 0))
    params = dict(params or {})
    messages = []

    if imu is not None:
        t_f, down_f, gyro_f = (np.asarray(x, float) for x in imu)
        ts = sample_time(t_f, "the IMU stream")
        ts_mag = sample_time(t, "the magnetometer") if time_step is None else time_step
        messages.append(f"fusion: ran at the IMU rate, {1 / ts:.0f} Hz, with the magnetometer's "
                        f"{1 / ts_mag:.0f} Hz samples " + ("held until the next one" if mode == "offline"
                                                           else "given as they arrive"))
    else:
        if gyro is None:
            raise UserError("fusion needs a gyro; give --gyro FILE or use --fusion off")
        t_f, down_f, gyro_f = t, down, np.asarray(gyro, float)
        ts = ts_mag = sample_time(t) if time_step is None else time_step
    mag_finite = None
    if mode == "online":
        # The online filter skips an all-zero sample: each magnetometer sample goes in once, at the
        # first IMU sample at or after it; withheld samples are not given at all.
        k = np.searchsorted(t_f, t, side="left")
        give = (k < len(t_f)) & usable
        mag_f = np.zeros((len(t_f), 3))
        mag_f[k[give]] = mag[give]
    else:
        # offlineVQF does not skip zeros (they pull the heading to the gyro-only one): hold the last
        # finite sample instead. Samples without a calibration go in as they are (the caller passes the
        # raw field there), for VQF's own rejection, and are flagged below.
        src = np.flatnonzero(finite)
        if src.size == 0:
            mag_f = np.zeros((len(t_f), 3))
        elif imu is None and src.size == n:
            mag_f = mag                     # one rate, every sample finite: nothing to hold
            mag_finite = finite
        else:
            j = np.clip(np.searchsorted(t[src], t_f, side="right") - 1, 0, src.size - 1)
            mag_f = mag[src[j]]
    acc_f = _specific_force(down_f)   # VQF wants specific force, m/s^2
    gyr_f = _clean(gyro_f)
    mag_f = _clean(mag_f, mag_finite)

    starts = gap_starts(t_f, ts)
    real = None
    if starts.size:
        dt_gap = t_f[starts] - t_f[starts - 1]
        bridged, starts = starts[dt_gap <= bridge_s], starts[dt_gap > bridge_s]
        # Bounded: each virtual row costs what a recorded one does, so past the bound a gap restarts instead.
        max_rows = int(BRIDGE_MAX_EXTRA * len(t_f))
        bridged, over = bridge_within(t_f, ts, bridged, max_rows)
        if over.size:
            starts = np.sort(np.concatenate([starts, over]))
        messages.extend(_gap_note(t_f, starts, ts, mode, bridged, bridge_s, over, max_rows))
        if bridged.size:
            gyr_f, acc_f, mag_f, real = bridge(t_f, ts, bridged, gyr_f, acc_f, mag_f, interp_mag=mode == "offline")
    run_starts = starts if real is None else real[starts]
    pieces = []
    for s in _runs(len(gyr_f), run_starts):
        # The filter steps by the median interval: across a gap it would not turn the gyro for the time
        # without rows, so each run between the gaps too long to bridge is filtered on its own.
        g_s, a_s, m_s = (x[s] if run_starts.size else x for x in (gyr_f, acc_f, mag_f))
        if mode == "offline":
            pieces.append(vqf.offlineVQF(g_s, a_s, m_s, ts, params))
        else:
            pieces.append(vqf.VQF(ts, -1.0, ts_mag, **params).updateBatch(g_s, a_s, m_s))
    if len(pieces) == 1:
        out = pieces[0]
        q_enu = out["quat9D"]                # to_earth (and interpolate) normalise it
        dist_f = np.asarray(out["magDistDetected"], bool)
        bias_f = np.asarray(out["bias"], float)
    else:
        q_enu = np.concatenate([p["quat9D"] for p in pieces])
        dist_f = np.concatenate([np.asarray(p["magDistDetected"], bool) for p in pieces])
        bias_f = np.concatenate([np.asarray(p["bias"], float) for p in pieces])
    if real is not None:
        # Only the recorded rows: the virtual ones carried the filter across the bridged gaps.
        q_enu, dist_f, bias_f = np.asarray(q_enu)[real], dist_f[real], bias_f[real]
    if imu is not None:
        q_enu = quat.interpolate(t_f, q_enu, t)
        idx = np.clip(np.searchsorted(t_f, t, side="left"), 0, len(t_f) - 1)
        dist, bias = dist_f[idx], bias_f[idx]
    else:
        dist, bias = dist_f, bias_f
    q, roll, pitch, head, norm_m, dips = _attitude(q_enu, mag, earth, frame)

    # Own disturbance test: the calibrated field against the calibration's field and inclination.
    refs = {}
    if field_strength is not None and np.isfinite(field_strength) and field_strength > 0:
        f_ref, refs["field"] = float(field_strength), "calibration"
    else:
        f_ref, refs["field"] = median(norm_m[usable], overwrite=True) if usable.any() else float("nan"), "median |m|"
    if inclination_deg is not None and np.isfinite(inclination_deg):
        i_ref, refs["inclination"] = float(inclination_deg), inclination_source
    else:
        i_ref = median(dips[usable], overwrite=True) if usable.any() else float("nan")
        refs["inclination"] = "median dip of the fused data"
    with np.errstate(invalid="ignore"):
        own = (np.abs(norm_m / f_ref - 1.0) > NORM_TOLERANCE) | (np.abs(dips - i_ref) > DIP_TOLERANCE_DEG)
    own &= usable
    if dist.mean() > 0.95 and own.mean() < 0.05:
        # VQF flags everything until it accepts a field reference, which needs fast turns
        # (magNewMinGyr, 20 deg/s, for magNewTime, 20 s): its state then says nothing.
        messages.append(f"VQF's disturbance state is set on {100 * dist.mean():.0f} % of samples: it never "
                        "accepted a field reference (the recording does not turn fast enough for long enough); "
                        "mag_disturbed uses the calibration's field and dip test alone")
        dist = np.zeros_like(dist)
    disturbed = own | dist | ~usable

    static = static_heading_deg(down, mag)
    settling = settling_rows(t, t_f, starts) if mode == "online" else None
    return FusionResult(t, roll, pitch, head, q, disturbed, own, dist, usable, static, f_ref, i_ref, earth,
                        "vqf-" + mode, 1.0 / ts, bias, refs, messages, settling)


class OnlineFusion:
    """Causal fusion, one sample at a time (for live streams).

    Parameters
    ----------
    ts : float
        Gyro (and accelerometer) sampling interval, seconds.
    ts_mag : float, optional
        Magnetometer sampling interval, seconds (default ``ts``).
    earth : {"ned", "enu"}
    frame : {"z-down", "z-up"}

    Notes
    -----
    Give :meth:`update` the normalised body-frame sensors (gravity direction
    in g, rad/s, calibrated Gauss); pass ``mag=None`` when there is no new
    magnetometer sample.
    """

    def __init__(self, ts: float, ts_mag: float | None = None, earth: str = "ned", frame: str = "z-down",
                 **params):
        vqf = _vqf()
        if earth not in quat.EARTH_FRAMES:
            raise UserError(f"--earth {earth!r}: use ned or enu")
        self.earth, self.frame = earth, frame
        self._f = vqf.VQF(ts, -1.0, ts_mag if ts_mag else -1.0, **params)

    def update(self, down, gyro, mag=None):
        """Feed one sample; returns ``(q, heading_deg, mag_disturbed)`` (q body-to-earth, scalar first).

        Parameters
        ----------
        down : array_like, shape (3,)
            Gravity direction, body axes, g.
        gyro : array_like, shape (3,)
            Body rates, rad/s.
        mag : array_like, shape (3,), optional
            Calibrated field, body axes, Gauss; None when there is no new sample.
        """
        self._f.updateGyr(np.ascontiguousarray(gyro, float))
        self._f.updateAcc(np.ascontiguousarray(-np.asarray(down, float) * STANDARD_GRAVITY))
        if mag is not None and np.all(np.isfinite(mag)):
            self._f.updateMag(np.ascontiguousarray(mag, float))
        q = quat.to_earth(np.asarray(self._f.getQuat9D()), self.earth)
        return q, float(quat.heading_deg(q[None], self.earth)[0]), bool(self._f.getMagDistDetected())
