"""Time bases of demonstrations and rollouts."""

import numpy as np
import pytest

from hrca.dmp.timing import demo_timing, rollout_clock, rollout_times
from hrca.errors import InvalidInputError


def test_rollout_times_end_exactly_at_until():
    times = rollout_times(2.0, 0.3, 2.5)
    assert times[-1] == 2.5
    assert np.allclose(np.diff(times)[:-1], 0.3)
    assert np.array_equal(rollout_times(1.0, 0.25, None), [0, 0.25, 0.5, 0.75, 1.0])


def test_rollout_times_refuse_absurd_requests():
    with pytest.raises(InvalidInputError, match="at most 10000000"):
        rollout_times(1.0, 1e-9, None)


def test_clock_integrates_no_coarser_than_the_demonstration():
    clock = rollout_clock(tau=4.0, dt=0.002, duration=8.0, step=0.05, until=10.0)
    assert clock.tau == 8.0
    # The demonstration's 2 ms, stretched to the 8 s movement, is 4 ms: 13 parts per 50 ms.
    assert clock.stride == 13
    assert np.array_equal(clock.fine[:: clock.stride], clock.times)
    assert np.diff(clock.fine).max() <= 0.004 + 1e-12
    assert clock.times[-1] == 10.0


def test_clock_at_the_demonstration_step_needs_no_refinement():
    clock = rollout_clock(tau=4.0, dt=0.002, duration=None, step=None, until=None)
    assert clock.stride == 1
    assert np.array_equal(clock.fine, clock.times)


def test_demo_timing_uses_the_median_step():
    times = np.r_[np.arange(0.0, 1.0, 0.001), np.arange(1.5, 2.0, 0.001)]
    timing = demo_timing(times + 100.0, n_basis=10)
    assert timing.times[0] == 0.0
    assert timing.dt == pytest.approx(0.001)
    assert timing.tau == pytest.approx(times[-1] - times[0])
