"""The n-dimensional position DMP."""

import numpy as np
import pytest

from hrca.dmp import PositionDMP
from hrca.errors import InvalidInputError
from hrca.profiles import smoothstep


def wave(n_dims, n_samples=1200, duration=3.0):
    times = np.linspace(0.0, duration, n_samples)
    sigma = smoothstep(times / duration)[:, None]
    k = np.arange(1, n_dims + 1)
    return times, 0.1 * k * sigma + 0.02 * np.cos(k) * np.sin(np.pi * sigma) ** 2


@pytest.mark.parametrize("n_dims", [1, 2, 7])
def test_any_dimension_reproduces_and_generalises(n_dims):
    times, positions = wave(n_dims)
    dmp = PositionDMP.fit(times, positions, n_basis=40)
    assert dmp.n_dims == n_dims
    traj = dmp.rollout()
    assert traj.positions.shape == positions.shape
    assert np.sqrt(np.mean((traj.positions - positions) ** 2)) <= 1e-5
    goal = positions[-1] + 0.05
    held = dmp.rollout(goal=goal, until=1.25 * dmp.tau)
    assert np.abs(held.positions[-1] - goal).max() <= 1e-4


def test_one_dimensional_positions_may_be_a_flat_array():
    times, positions = wave(1)
    flat = PositionDMP.fit(times, positions[:, 0])
    np.testing.assert_allclose(
        flat.rollout().positions,
        PositionDMP.fit(times, positions).rollout().positions,
        rtol=0,
        atol=1e-12,
    )


def test_start_and_goal_move_the_path(rng):
    times, positions = wave(3)
    dmp = PositionDMP.fit(times, positions)
    start = positions[0] + rng.normal(0, 0.02, 3)
    goal = positions[-1] + rng.normal(0, 0.02, 3)
    traj = dmp.rollout(start, goal, until=4.0)
    assert np.allclose(traj.positions[0], start, rtol=0, atol=1e-15)
    assert np.abs(traj.positions[-1] - goal).max() <= 1e-4
    assert np.array_equal(traj.velocities[0], np.zeros(3))


def test_output_grid_follows_dt_and_until():
    times, positions = wave(2)
    dmp = PositionDMP.fit(times, positions)
    traj = dmp.rollout(dt=0.01, until=3.005)
    assert traj.times[0] == 0.0
    assert traj.times[-1] == pytest.approx(3.005)
    assert np.allclose(np.diff(traj.times)[:-1], 0.01)
    assert traj.positions.shape == (traj.times.size, 2)


def test_uneven_time_stamps_are_fine(rng):
    times, positions = wave(2)
    jittered = times + rng.uniform(-2e-4, 2e-4, times.size) * (np.arange(times.size) % 2)
    traj = PositionDMP.fit(jittered, positions).rollout(dt=1e-3)
    at_samples = np.stack(
        [np.interp(jittered - jittered[0], traj.times, traj.positions[:, d]) for d in range(2)],
        axis=1,
    )
    assert np.sqrt(np.mean((at_samples - positions) ** 2)) <= 2e-5


def test_regularization_shrinks_the_weights():
    times, positions = wave(3)
    norms = [
        np.linalg.norm(PositionDMP.fit(times, positions, regularization=r).forcing.weights)
        for r in (0.0, 1e-4, 1e-2)
    ]
    assert norms[0] > norms[1] > norms[2]


def test_save_load_round_trip(tmp_path):
    times, positions = wave(4)
    dmp = PositionDMP.fit(times, positions, alpha_z=30.0, beta_z=7.5, n_basis=20)
    dmp.save(tmp_path / "p.json")
    loaded = PositionDMP.load(tmp_path / "p.json")
    assert loaded.settings == dmp.settings
    np.testing.assert_array_equal(loaded.forcing.weights, dmp.forcing.weights)  # stored
    np.testing.assert_allclose(
        loaded.rollout().positions, dmp.rollout().positions, rtol=0, atol=1e-12
    )


def test_bad_start_or_goal_shape_is_reported():
    times, positions = wave(3)
    dmp = PositionDMP.fit(times, positions)
    with pytest.raises(InvalidInputError, match=r"goals must have shape \(3,\) or \(B, 3\)"):
        dmp.rollout(goal=[0.0, 1.0])
    with pytest.raises(InvalidInputError, match="starts holds NaN"):
        dmp.rollout(start=[0.0, np.nan, 1.0])


def test_one_dimensional_goal_may_be_a_scalar():
    times, positions = wave(1)
    dmp = PositionDMP.fit(times, positions)
    np.testing.assert_allclose(
        dmp.rollout(goal=0.7).positions, dmp.rollout(goal=[0.7]).positions, rtol=0, atol=1e-12
    )


def test_zero_dimensional_positions_are_refused():
    times, _ = wave(1)
    with pytest.raises(InvalidInputError, match=r"positions must have shape \(1200, n\)"):
        PositionDMP.fit(times, np.zeros((times.size, 0)))
