"""The axis search computes each pair {P, -P} once: the ranking of all 48 maps, as the loop over every map gave it."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass import inspect
from ecompass.conventions import signed_permutations
from ecompass.coverage import region_index
from ecompass.median import median


def every_map(down, mag):
    """The former loop over all 48 maps (each one solved on its own)."""
    d = inspect._unit(np.asarray(down, float))
    m = np.asarray(mag, float)
    reg = region_index(d)
    counts = np.bincount(reg[reg >= 0], minlength=100)
    w = np.where(reg >= 0, 1.0 / np.maximum(counts[np.clip(reg, 0, None)], 1), 0.0)
    w = w / w.sum()
    dc = d - w @ d
    gram = (dc * w[:, None]).T @ dc + inspect.RIDGE * np.eye(3)
    out = []
    for p in signed_permutations():
        y = np.einsum("ij,ij->i", d, m @ p.T)
        yc = y - w @ y
        c = np.linalg.solve(gram, (dc * w[:, None]).T @ yc)
        r = yc - dc @ c
        strength = median(np.linalg.norm(m @ p.T - c, axis=1), overwrite=True)
        out.append((p, float(np.degrees(np.sqrt(w @ (r ** 2)) / max(strength, 1e-12))), c))
    out.sort(key=lambda x: x[1])
    return out


def _bits(ranking):
    return [(p.tobytes(), np.float64(s).tobytes(), c.tobytes()) for p, s, c in ranking]


@settings(max_examples=40, deadline=None)
@given(st.integers(5, 3000), st.integers(0, 2**32 - 1), st.sampled_from(["random", "zeros", "level", "offset"]))
def test_pairs_give_the_ranking_of_every_map(n, seed, kind):
    rng = np.random.default_rng(seed)
    down = rng.normal(size=(n, 3))
    mag = rng.normal(size=(n, 3)) * 0.4
    if kind == "zeros":
        mag[::3, 1] = 0.0
        down[::4, 0] = -0.0
    elif kind == "level":
        down = np.tile([0.0, 0.0, 1.0], (n, 1)) + rng.normal(size=(n, 3)) * 1e-3
    elif kind == "offset":
        mag += np.array([0.3, -0.2, 0.5])
    assert _bits(inspect.axis_search(down, mag)) == _bits(every_map(down, mag))

