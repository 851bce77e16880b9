"""The quaternion DMP on its own."""

import numpy as np
import pytest

from hrca.dmp import QuaternionDMP
from hrca.dmp.synthetic import smoothstep
from hrca.geometry import quat_angle, quat_exp, quat_multiply


def turn(n_samples=1500, duration=3.0, total_deg=70.0):
    times = np.linspace(0.0, duration, n_samples)
    sigma = smoothstep(times / duration)[:, None]
    axis = np.array([0.2, -0.6, 0.77])
    axis /= np.linalg.norm(axis)
    wobble = 0.15 * np.sin(np.pi * sigma) ** 2 * np.array([1.0, 0.3, 0.0])
    vectors = np.radians(total_deg) * sigma * axis + wobble
    return times, quat_multiply(quat_exp(0.5 * vectors), quat_exp([0.3, 0.1, -0.2]))


def test_reproduces_and_reaches_new_goals(rng):
    times, quaternions = turn()
    dmp = QuaternionDMP.fit(times, quaternions)
    traj = dmp.rollout()
    assert np.degrees(np.sqrt(np.mean(quat_angle(traj.quaternions, quaternions) ** 2))) <= 0.005
    for _ in range(5):
        goal = quat_multiply(quat_exp(rng.normal(0, 0.3, 3)), quaternions[-1])
        held = dmp.rollout(goal=goal, until=1.25 * dmp.tau)
        assert np.degrees(quat_angle(held.quaternions[-1], goal)) <= 0.01


def test_goal_given_with_either_sign_gives_the_same_rotation():
    times, quaternions = turn()
    dmp = QuaternionDMP.fit(times, quaternions)
    goal = quat_multiply(quat_exp([0.2, 0.0, 0.1]), quaternions[-1])
    plus = dmp.rollout(goal=goal).quaternions
    minus = dmp.rollout(goal=-goal).quaternions
    assert quat_angle(plus, minus).max() <= 1e-12


def test_rotation_about_a_fixed_axis_matches_the_position_dmp():
    """About a fixed axis the quaternion DMP is the 1-D DMP of the angle."""
    from hrca.dmp import PositionDMP

    times = np.linspace(0.0, 2.0, 1000)
    angle = np.radians(80.0) * smoothstep(times / 2.0)
    axis = np.array([0.0, 0.0, 1.0])
    quaternions = quat_exp(0.5 * angle[:, None] * axis)
    rotation = QuaternionDMP.fit(times, quaternions).rollout(goal=quat_exp([0, 0, 0.9]))
    scalar = PositionDMP.fit(times, angle).rollout(goal=[1.8])
    rolled = 2 * np.arctan2(rotation.quaternions[:, 3], rotation.quaternions[:, 0])
    assert np.abs(rolled - scalar.positions[:, 0]).max() <= 1e-4
    assert np.abs(rotation.angular_velocities[:, 2] - scalar.velocities[:, 0]).max() <= 1e-3


def test_non_unit_input_is_normalised():
    times, quaternions = turn()
    scaled = quaternions * np.linspace(0.5, 3.0, times.size)[:, None]
    a = QuaternionDMP.fit(times, scaled).rollout().quaternions
    b = QuaternionDMP.fit(times, quaternions).rollout().quaternions
    assert quat_angle(a, b).max() <= 1e-9


def test_save_load_round_trip(tmp_path):
    times, quaternions = turn()
    dmp = QuaternionDMP.fit(times, quaternions, n_basis=30)
    dmp.save(tmp_path / "q.json")
    loaded = QuaternionDMP.load(tmp_path / "q.json")
    assert np.array_equal(loaded.rollout().quaternions, dmp.rollout().quaternions)


@pytest.mark.parametrize("goal", [[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
def test_bad_goal_is_reported(goal):
    times, quaternions = turn()
    dmp = QuaternionDMP.fit(times, quaternions)
    with pytest.raises(ValueError, match=r"zero norm|shape"):
        dmp.rollout(goal=goal)
