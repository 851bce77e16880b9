"""The quaternion DMP on its own."""

import numpy as np
import pytest

from hrca.dmp import QuaternionDMP
from hrca.errors import InvalidInputError
from hrca.geometry import quat_angle, quat_exp, quat_multiply
from hrca.profiles import smoothstep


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
    # Second-order RKMK against the exact linear discretisation: 0.2 % of the peak speed.
    assert np.abs(rotation.angular_velocities[:, 2] - scalar.velocities[:, 0]).max() <= 3e-3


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
    np.testing.assert_array_equal(loaded.forcing.weights, dmp.forcing.weights)  # stored
    np.testing.assert_allclose(
        loaded.rollout().quaternions, dmp.rollout().quaternions, rtol=0, atol=1e-12
    )


@pytest.mark.parametrize(
    ("goal", "message"),
    [([0.0, 0.0, 0.0, 0.0], "zero norm"), ([1.0, 0.0, 0.0], r"goals must have shape \(4,\)")],
)
def test_bad_goal_is_reported(goal, message):
    times, quaternions = turn()
    dmp = QuaternionDMP.fit(times, quaternions)
    with pytest.raises(InvalidInputError, match=message):
        dmp.rollout(goal=goal)


def axis_turn(total_deg, wobble_deg=0.0, cycles=0, n_samples=2000, duration=4.0):
    """A turn about z by total_deg with a wobble about x of wobble_deg at `cycles` cycles."""
    times = np.linspace(0.0, duration, n_samples)
    sigma = smoothstep(times / duration)
    vectors = np.zeros((n_samples, 3))
    vectors[:, 2] = np.radians(total_deg) * sigma
    vectors[:, 0] = (
        np.radians(wobble_deg) * np.sin(np.pi * sigma) ** 2 * np.cos(2 * np.pi * cycles * sigma)
    )
    # Compose the two so the path is not a one-axis turn.
    about_z = quat_exp(0.5 * vectors * [0, 0, 1])
    about_x = quat_exp(0.5 * vectors * [1, 0, 0])
    return times, quat_multiply(about_z, about_x)


@pytest.mark.parametrize(("total", "wobble", "cycles"), [(156, 35, 3), (120, 40, 4), (60, 25, 2)])
def test_large_turns_with_fast_wobbles_are_reproduced(total, wobble, cycles):
    times, quaternions = axis_turn(total, wobble, cycles)
    traj = QuaternionDMP.fit(times, quaternions).rollout()
    assert np.degrees(np.sqrt(np.mean(quat_angle(traj.quaternions, quaternions) ** 2))) <= 0.005


def test_a_goal_moved_past_half_a_turn_is_reached_by_going_on():
    """A 170° demo sent 20° further (190°) keeps turning the same way, it never spins back."""
    times, quaternions = axis_turn(170.0, 10.0, 1)
    dmp = QuaternionDMP.fit(times, quaternions)
    further = quat_multiply(quat_exp([0.0, 0.0, np.radians(10.0)]), quaternions[-1])
    for goal in (further, -further):
        moved = dmp.rollout(goal=goal, until=1.25 * dmp.tau)
        assert np.degrees(quat_angle(moved.quaternions[-1], goal)) <= 0.01
        deviation = quat_angle(moved.quaternions[: times.size], quaternions)
        assert np.degrees(deviation.max()) <= 20.0 + 1e-6


@pytest.mark.parametrize("total", [190.0, 250.0, 340.0])
def test_demonstrations_beyond_half_a_turn_are_refused(total):
    times, quaternions = axis_turn(total, 10.0, 1)
    with pytest.raises(InvalidInputError, match="unstable more than half a turn"):
        QuaternionDMP.fit(times, quaternions)


def test_orientation_that_returns_to_its_start_then_moves_does_not_blow_up():
    """The demo turns away and back (goal = start); then the goal turns by 1°."""
    times = np.linspace(0.0, 3.0, 1500)
    sigma = smoothstep(times / 3.0)
    quaternions = quat_exp(0.5 * np.radians(40.0) * np.sin(np.pi * sigma)[:, None] ** 2 * [0, 1, 0])
    dmp = QuaternionDMP.fit(times, quaternions)
    goal = quat_exp(0.5 * np.radians(1.0) * np.array([1.0, 0.0, 0.0]))
    traj = dmp.rollout(goal=goal, until=3.75)
    assert np.degrees(quat_angle(traj.quaternions[: times.size], quaternions).max()) <= 1.0 + 1e-6
    assert np.degrees(quat_angle(traj.quaternions[-1], goal)) <= 0.01


def test_a_file_with_a_non_unit_start_or_goal_is_refused(tmp_path):
    times, quaternions = turn()
    document = QuaternionDMP.fit(times, quaternions, n_basis=30).to_dict()
    document["goal"] = [2.0, 0.0, 0.0, 0.0]
    with pytest.raises(InvalidInputError, match=r"goal must be a unit quaternion.*norm 2"):
        QuaternionDMP.from_dict(document)
