"""Step changes of the distortion within one log."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ecompass.errors import UserError
from ecompass.fit import simulate as sim
from ecompass.segments import Segment, choose, detect_segments


def walk_log(n=4500, seed=0, step=(0.1, -0.2, 0.3), at=(1 / 3, 2 / 3), rest=0):
    """A random-walk log at 100 Hz whose hard iron changes by ``step`` between fractions ``at``."""
    rng = np.random.default_rng(seed)
    truth = sim.Truth(np.array([0.05, 0.02, -0.04]), np.eye(3), np.eye(3), 0.45, 65.0)
    rot = sim.attitudes_walk(n, rng)
    down, raw, _ = sim.samples(rot, truth, rng, 0.003, 0.003)
    i0, i1 = int(at[0] * n), int(at[1] * n)
    raw[i0:i1] += np.asarray(step)
    if rest:                                   # the sensor lying still at the start
        raw[:rest] = raw[rest] + rng.normal(0, 0.003, (rest, 3))
    return np.arange(n) * 0.01, raw, (i0, i1)


def test_a_hard_iron_step_gives_three_segments_and_two_states():
    t, raw, (i0, i1) = walk_log()
    segs = detect_segments(raw, t)
    assert len(segs) == 3
    assert [s.state for s in segs] == [0, 1, 0]
    assert abs(segs[0].stop - i0) < 0.02 * len(raw) and abs(segs[2].start - i1) < 0.02 * len(raw)
    # The middle segment's sphere is shifted by the step.
    assert np.allclose(segs[1].offset - segs[0].offset, [0.1, -0.2, 0.3], atol=0.02)


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 1000))
def test_no_step_no_segments(seed):
    t, raw, _ = walk_log(seed=seed, step=(0, 0, 0))
    assert len(detect_segments(raw, t)) == 1


def test_rest_at_the_start_is_not_a_step():
    t, raw, _ = walk_log(step=(0, 0, 0), rest=800)
    assert len(detect_segments(raw, t)) == 1


def test_choose_longest_or_asked_segment():
    segs = [Segment(0, 100, 0, 1, 0), Segment(100, 400, 1, 4, 1), Segment(400, 600, 4, 6, 0)]
    chosen, k = choose(segs, "auto")
    assert k == 2 and chosen == [segs[1]]
    chosen, k = choose(segs, 3)
    assert k == 3 and chosen == [segs[0], segs[2]]          # same state: calibrated together
    with pytest.raises(UserError, match="1..3"):
        choose(segs, 4)
    with pytest.raises(UserError, match="segment number"):
        choose(segs, "x")
