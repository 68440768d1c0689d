"""Step changes of the distortion within one recording.

A magnet attached to the board, a payload switched on, a battery swapped:
the hard iron changes, and one calibration over the whole log mixes two
distortion states and is wrong for both. This module finds such steps.

Method: optimal partitioning in time. The log is cut into short blocks;
for every interval of blocks a sphere is fitted in closed form (Kasa's
linear fit ``|m|^2 = 2 b.m + k``) from cumulative sums, and dynamic
programming finds, for each number of segments K, the partition with the
least total misfit. The largest K is kept whose every boundary is a real
step: the samples of one side do not fit the other side's sphere, their RMS
distance from it exceeding both :data:`STEP_MIN_G` and :data:`STEP_RATIO`
times that side's own scatter. A side whose samples cannot define a sphere
(the sensor at rest) is only ever tested against the other side. Segments
that fit each other's sphere are then given the same state.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Smallest misfit (Gauss, median block distance from the other side's sphere) that
#: counts as a step between two segments that each define a sphere ...
STEP_MIN_G = 0.02
#: ... and for a segment at rest against a sphere. Higher, because a sensor lying on
#: a table can see a field a few percent off the one it sees held up and turned
#: (BROAD trial 01: 0.03 G) without any change of its own distortion.
STEP_MIN_REST_G = 0.06
#: ... and its smallest ratio to the fitted side's own scatter.
STEP_RATIO = 4.0
#: Blocks the log is cut into (fewer for short logs: at least MIN_BLOCK samples each).
BLOCKS = 400
MIN_BLOCK = 20
#: Least spread of the field (RMS along the weakest axis, Gauss) for a side to define a sphere.
MIN_SPREAD_G = 0.05
MAX_SEGMENTS = 6
#: Shortest segment, as a fraction of the log (shorter ones are transitions).
MIN_SEGMENT_FRACTION = 0.05


@dataclass
class Segment:
    """A time interval with one distortion state.

    Attributes
    ----------
    start, stop : int
        Sample indices ``[start, stop)`` into the arrays given. Samples of a
        transition between two segments belong to neither.
    t_start, t_end : float
        Seconds.
    state : int
        Segments with the same state share a distortion (0, 1, ...).
    offset : numpy.ndarray or None
        Sphere centre of the segment alone, Gauss (``None`` if the segment
        does not define a sphere, for example at rest).
    """

    start: int
    stop: int
    t_start: float
    t_end: float
    state: int = 0
    offset: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    @property
    def samples(self) -> int:
        return self.stop - self.start

    def describe(self, k: int) -> str:
        o = "" if self.offset is None else " sphere centre [" + ", ".join(f"{x:+.3f}" for x in self.offset) + "] G"
        n = f"{self.samples} sample{'' if self.samples == 1 else 's'}"
        return (f"segment {k}: {self.t_start:.1f}-{self.t_end:.1f} s, {n}, "
                f"state {'ABCDEFGH'[self.state]}{o}")


class _Sums:
    """Cumulative block sums for closed-form sphere fits on any block interval."""

    def __init__(self, x: np.ndarray, edges: np.ndarray, scale: float = 1.0):
        self.scale = scale
        z = np.column_stack([x, np.ones(len(x))])
        w = np.einsum("ij,ij->i", x, x)
        nb = len(edges) - 1
        zz = np.zeros((nb + 1, 4, 4))
        zw = np.zeros((nb + 1, 4))
        ww = np.zeros(nb + 1)
        xx = np.zeros((nb + 1, 3, 3))
        for k in range(nb):
            a, b = edges[k], edges[k + 1]
            zk = z[a:b]
            zz[k + 1] = zk.T @ zk
            zw[k + 1] = zk.T @ w[a:b]
            ww[k + 1] = w[a:b] @ w[a:b]
            xx[k + 1] = x[a:b].T @ x[a:b]
        self.zz, self.zw, self.ww, self.xx = (np.cumsum(zz, 0), np.cumsum(zw, 0), np.cumsum(ww, 0),
                                               np.cumsum(xx, 0))
        self.edges = edges

    def get(self, i, j):
        return (self.zz[j] - self.zz[i], self.zw[j] - self.zw[i], self.ww[j] - self.ww[i],
                self.xx[j] - self.xx[i], self.edges[j] - self.edges[i])

    def fit(self, i, j):
        """``(beta, cost, n, defined)`` of the Kasa fit on blocks ``[i, j)``.

        ``beta = (2b, k)``; ``cost`` is the sum of squared algebraic residuals.
        """
        zz, zw, ww, xx, n = self.get(i, j)
        ridge = 1e-9 * (np.trace(zz) + 1.0)
        beta = np.linalg.solve(zz + ridge * np.eye(4), zw)
        cost = ww - 2 * beta @ zw + beta @ zz @ beta
        mean = zz[3, :3] / max(n, 1)
        cov = xx / max(n, 1) - np.outer(mean, mean)
        centre = beta[:3] / 2
        r2 = beta[3] + centre @ centre
        spread = np.sqrt(max(np.linalg.eigvalsh(cov)[0], 0.0))
        defined = bool(r2 > 0 and spread * self.scale > MIN_SPREAD_G)
        return beta, max(cost, 0.0), n, defined

    def misfit(self, beta, i, j):
        """RMS geometric distance (scaled units) of blocks ``[i, j)`` from sphere ``beta``."""
        zz, zw, ww, _, n = self.get(i, j)
        cost = max(ww - 2 * beta @ zw + beta @ zz @ beta, 0.0)
        centre = beta[:3] / 2
        r = np.sqrt(max(beta[3] + centre @ centre, 1e-12))
        return np.sqrt(cost / max(n, 1)) / (2 * r)


def _cost_matrix(s: _Sums, min_blocks: int) -> np.ndarray:
    """Kasa misfit of every block interval ``[i, j)`` (inf where shorter than ``min_blocks``)."""
    nb = len(s.edges) - 1
    i, j = np.triu_indices(nb + 1, k=min_blocks)
    zz = s.zz[j] - s.zz[i]
    zw = s.zw[j] - s.zw[i]
    ww = s.ww[j] - s.ww[i]
    ridge = 1e-9 * (np.trace(zz, axis1=1, axis2=2) + 1.0)
    beta = np.linalg.solve(zz + ridge[:, None, None] * np.eye(4), zw[..., None])[..., 0]
    cost = ww - 2 * np.einsum("ki,ki->k", beta, zw) + np.einsum("ki,kij,kj->k", beta, zz, beta)
    out = np.full((nb + 1, nb + 1), np.inf)
    out[i, j] = np.maximum(cost, 0.0)
    return out


def _partitions(cost: np.ndarray, kmax: int):
    """Optimal cut points for 1..kmax segments (dynamic programming over blocks)."""
    nb = cost.shape[0] - 1
    best = cost[0].copy()                     # best[j]: one segment covering [0, j)
    back = []
    out = {1: [0, nb]}
    for k in range(2, kmax + 1):
        tot = best[:, None] + cost            # tot[i, j]: k-1 segments to i, then [i, j)
        arg = np.argmin(tot, axis=0)
        best = tot[arg, np.arange(nb + 1)]
        back.append(arg)
        if not np.isfinite(best[nb]):
            break
        cuts = [nb]
        j = nb
        for a in reversed(back):
            j = int(a[j])
            cuts.append(j)
        out[k] = sorted(cuts + [0])
    return out


def _block_misfits(s: _Sums, beta, i, j) -> np.ndarray:
    """RMS distance (Gauss) of each block in ``[i, j)`` from sphere ``beta``."""
    return np.array([s.misfit(beta, k, k + 1) for k in range(i, j)]) * s.scale


def _inconsistent(s: _Sums, a, b, c, d, scale=None) -> bool:
    """Do blocks ``[a, b)`` and ``[c, d)`` come from different spheres?

    For each side that defines a sphere, the other side's typical (median)
    block misfit is compared with how well the side fits its own blocks: it
    must exceed :data:`STEP_MIN_G`, :data:`STEP_RATIO` times the own RMS and
    twice the own 95th-percentile block misfit. Medians and percentiles keep
    the few wild samples of a transition (the magnet being attached) from
    deciding.
    """
    fits = {(a, b): s.fit(a, b), (c, d): s.fit(c, d)}
    for own, other in (((a, b), (c, d)), ((c, d), (a, b))):
        beta, _, _, defined = fits[own]
        if not defined:
            continue
        mine = _block_misfits(s, beta, *own)
        cross = float(np.median(_block_misfits(s, beta, *other)))
        floor = STEP_MIN_G if fits[other][3] else STEP_MIN_REST_G
        if cross > max(floor, STEP_RATIO * float(np.median(mine)), 2.0 * float(np.percentile(mine, 95))):
            return True
    return False


def _running_median(x: np.ndarray, w: int = 15) -> np.ndarray:
    if len(x) < w:
        return np.full(len(x), np.median(x) if len(x) else 0.0)
    v = np.lib.stride_tricks.sliding_window_view(x, w)
    m = np.median(v, axis=1)
    return np.concatenate([np.full(w // 2, m[0]), m, np.full(len(x) - len(m) - w // 2, m[-1])])


def _side_model(s: _Sums, mag, centre, scale, seg: Segment, tail: bool):
    """Per-sample misfit (Gauss) of a segment's own model, and its threshold, or ``None``.

    A segment that defines a sphere is judged by the distance from it; one
    at rest (its end blocks within :data:`STEP_MIN_G`) by the distance from
    its resting reading.
    """
    a, b = seg.info["blocks"]
    beta, _, _, defined = s.fit(a, b)
    if defined:
        c0 = beta[:3] / 2
        r = np.sqrt(max(beta[3] + c0 @ c0, 1e-12))
        thr = max(0.5 * STEP_MIN_G, STEP_RATIO * float(np.median(_block_misfits(s, beta, a, b))))

        def f(m):
            return np.abs(np.linalg.norm((m - centre) / scale - c0, axis=1) - r) * scale
        return f, thr
    # The resting reading from the blocks just outside the refinement window.
    lo, hi = ((s.edges[max(a, b - 5)], s.edges[max(a + 1, b - 3)]) if tail
              else (s.edges[min(b - 1, a + 3)], s.edges[min(b, a + 5)]))
    ref = np.median(mag[lo:hi], axis=0)
    spread = float(np.median(np.linalg.norm(mag[lo:hi] - ref, axis=1)))
    if spread > STEP_MIN_G:
        return None
    thr = max(0.5 * STEP_MIN_G, STEP_RATIO * spread)
    return (lambda m: np.linalg.norm(m - ref, axis=1)), thr


def _refine_boundary(s: _Sums, mag, centre, scale, left: Segment, right: Segment) -> None:
    """Move a block boundary to sample resolution; samples that fit neither side are left out.

    Within three blocks of the boundary, the left segment ends where its
    model stops fitting (running median of the misfit above threshold) and
    the right one starts where its model starts fitting, so the few samples
    of the transition itself (a magnet being attached) belong to neither.
    """
    c = right.info["blocks"][0]
    lo = s.edges[max(c - 3, left.info["blocks"][0])]
    hi = s.edges[min(c + 3, right.info["blocks"][1])]
    w = mag[lo:hi]
    ml = _side_model(s, mag, centre, scale, left, tail=True)
    mr = _side_model(s, mag, centre, scale, right, tail=False)
    end = start = s.edges[c]
    if ml is not None:
        bad = np.flatnonzero(_running_median(ml[0](w)) > ml[1])
        end = lo + int(bad[0]) if bad.size else hi
    if mr is not None:
        bad = np.flatnonzero(_running_median(mr[0](w)) > mr[1])
        start = lo + int(bad[-1]) + 1 if bad.size else lo
    if ml is None:
        end = start
    if mr is None:
        start = end
    if end > start:                       # both fit in between: split the overlap
        end = start = (end + start) // 2
    left.stop, right.start = int(max(end, left.start + 1)), int(min(max(start, end), right.stop - 1))


def detect_segments(mag: np.ndarray, t: np.ndarray | None = None) -> list:
    """Find step changes of the distortion.

    Parameters
    ----------
    mag : numpy.ndarray, shape (N, 3)
        Raw field, Gauss (finite rows only).
    t : numpy.ndarray, shape (N,), optional
        Time, seconds (sample index when not given).

    Returns
    -------
    list of Segment
        One segment (state 0) when there is no step.
    """
    mag = np.asarray(mag, float)
    n = len(mag)
    t = np.arange(n, dtype=float) if t is None else np.asarray(t, float)
    if n < 4 * MIN_BLOCK:
        return [Segment(0, n, float(t[0]) if n else 0.0, float(t[-1]) if n else 0.0)]
    nb = int(min(BLOCKS, n // MIN_BLOCK))
    edges = np.linspace(0, n, nb + 1).round().astype(int)
    # Centre and scale only condition the sums; the median magnitude is a
    # typical size even when the log is mostly at rest.
    centre = np.median(mag, axis=0)
    scale = float(np.median(np.linalg.norm(mag, axis=1))) or 1.0
    s = _Sums((mag - centre) / scale, edges, scale)
    min_blocks = max(2, int(np.ceil(nb * MIN_SEGMENT_FRACTION)))
    parts = _partitions(_cost_matrix(s, min_blocks), MAX_SEGMENTS)
    cuts = parts[1]
    for k in sorted(parts):
        c = parts[k]
        if k > 1 and all(_inconsistent(s, c[q], c[q + 1], c[q + 1], c[q + 2], scale)
                                       for q in range(k - 1)):
            cuts = c
    segs = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        beta, _, _, defined = s.fit(a, b)
        off = centre + scale * beta[:3] / 2 if defined else None
        segs.append(Segment(int(edges[a]), int(edges[b]), float(t[edges[a]]), float(t[edges[b] - 1]), 0, off,
                            {"blocks": (a, b)}))
    for left, right in zip(segs[:-1], segs[1:]):
        _refine_boundary(s, mag, centre, scale, left, right)
    for sg in segs:
        sg.t_start, sg.t_end = float(t[sg.start]), float(t[max(sg.stop - 1, sg.start)])
    # States: a segment joins the first earlier state it is consistent with.
    states = []
    for seg in segs:
        a, b = seg.info["blocks"]
        for k, members in enumerate(states):
            if not any(_inconsistent(s, a, b, *m.info["blocks"], scale) for m in members):
                seg.state = k
                members.append(seg)
                break
        else:
            seg.state = len(states)
            states.append([seg])
    return segs


def choose(segs: list, segment) -> tuple[list, int]:
    """Rows to calibrate on and the chosen segment's number (1-based).

    Parameters
    ----------
    segs : list of Segment
    segment : int, "auto" or None
        1-based segment number; ``auto``/``None`` picks the longest.

    Returns
    -------
    (list of Segment, int)
        The chosen segment and every other segment of the same state.
    """
    from .errors import UserError

    if segment in (None, "auto"):
        k = int(np.argmax([sg.samples for sg in segs]))
    else:
        try:
            k = int(segment) - 1
        except (TypeError, ValueError):
            raise UserError(f"--segment {segment!r}: give a segment number (1..{len(segs)}) or auto") from None
        if not 0 <= k < len(segs):
            raise UserError(f"--segment {segment}: the recording has {len(segs)} segment(s); "
                            f"give 1..{len(segs)} or auto")
    st = segs[k].state
    return [sg for sg in segs if sg.state == st], k + 1
