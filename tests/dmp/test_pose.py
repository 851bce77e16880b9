"""Acceptance tests of the 6-DoF DMP: reproduce, generalise, hold, scale, survive bad input."""

import json

import numpy as np
import pytest

from hrca.dmp import DMPSettings, PoseDMP
from hrca.dmp.synthetic import synthetic_demonstration
from hrca.errors import FileFormatError, InvalidInputError
from hrca.geometry import Pose, quat_angle, quat_exp, quat_multiply


def rms(values):
    return float(np.sqrt(np.mean(np.square(values))))


def position_rmse(a, b):
    return rms(np.linalg.norm(a - b, axis=-1))


def angle_rmse_deg(a, b):
    return np.degrees(rms(quat_angle(a, b)))


@pytest.fixture(scope="module")
def dmp(demo):
    return PoseDMP.fit(demo.times, demo.positions, demo.quaternions, n_basis=50)


def moved_goal(demo, rng, distance=0.05, angle_deg=15.0):
    offset = rng.normal(size=3)
    axis = rng.normal(size=3)
    position = demo.positions[-1] + distance * offset / np.linalg.norm(offset)
    turn = quat_exp(0.5 * np.radians(angle_deg) * axis / np.linalg.norm(axis))
    return Pose(position, quat_multiply(turn, demo.quaternions[-1]))


def test_reproduces_the_demonstration(dmp, demo):
    traj = dmp.rollout()
    assert np.allclose(traj.times, demo.times, atol=1e-12)
    assert position_rmse(traj.positions, demo.positions) <= 1e-5  # 0.01 mm
    assert angle_rmse_deg(traj.quaternions, demo.quaternions) <= 0.005


@pytest.mark.parametrize("seed", range(5))
def test_reaches_a_new_goal_and_holds_it(dmp, demo, seed):
    goal = moved_goal(demo, np.random.default_rng(seed))
    start = Pose(demo.positions[0] + [0.02, -0.01, 0.03], demo.quaternions[0])
    traj = dmp.rollout(start=start, goal=goal, until=1.25 * dmp.tau)
    assert traj.times[-1] == pytest.approx(1.25 * dmp.tau)
    distance, angle = traj.pose(-1).distance(goal)
    assert distance <= 1e-4  # 0.1 mm
    assert np.degrees(angle) <= 0.01
    after = traj.times >= dmp.tau
    assert np.linalg.norm(traj.velocities[after][-1]) < 1e-4
    assert np.all(np.linalg.norm(traj.positions[after] - goal.position, axis=1) <= 1e-3)


def test_new_goal_keeps_the_demonstrated_shape(dmp, demo):
    """Without (g − y0) scaling the path is the demonstration moved to the new goal."""
    goal = Pose(demo.positions[-1] + [0.03, 0.0, -0.02], demo.quaternions[-1])
    traj = dmp.rollout(goal=goal)
    shift = traj.positions - demo.positions
    # The offset blends in from 0 at the start to the goal offset, never more.
    assert np.all(np.abs(shift) <= np.abs(goal.position - demo.positions[-1]) + 1e-5)


def test_goal_equal_to_start_in_a_coordinate_does_not_blow_up():
    """z starts and ends at the same height in the demo, then its goal moves by 1 mm."""
    times = np.linspace(0.0, 3.0, 1500)
    u = times / 3.0
    sigma = u**4 * (35 - 84 * u + 70 * u**2 - 20 * u**3)
    positions = np.stack(
        [0.4 + 0.2 * sigma, 0.1 * sigma, 0.3 + 0.05 * np.sin(np.pi * sigma) ** 2], axis=1
    )
    quaternions = np.tile([1.0, 0.0, 0.0, 0.0], (times.size, 1))
    dmp = PoseDMP.fit(times, positions, quaternions)
    goal = Pose(positions[-1] + [0.0, 0.0, 0.001], quaternions[-1])
    traj = dmp.rollout(goal=goal, until=3.75)
    deviation = np.abs(traj.positions[: times.size, 2] - positions[:, 2])
    assert deviation.max() <= 0.001 + 1e-5
    assert abs(traj.positions[-1, 2] - goal.position[2]) <= 1e-4


def test_hemisphere_crossing_learns_the_continuous_motion(dmp, demo, rng):
    flips = rng.choice([-1.0, 1.0], size=(demo.times.size, 1))
    mixed = PoseDMP.fit(demo.times, demo.positions, demo.quaternions * flips)
    smooth = dmp.rollout()
    traj = mixed.rollout()
    assert np.degrees(quat_angle(traj.quaternions, smooth.quaternions).max()) <= 1e-6
    assert angle_rmse_deg(traj.quaternions, demo.quaternions) <= 0.005
    assert np.abs(np.linalg.norm(traj.quaternions, axis=1) - 1.0).max() <= 1e-9


def test_outputs_stay_unit_on_long_rollouts(dmp, demo, rng):
    goal = moved_goal(demo, rng, angle_deg=120.0)
    traj = dmp.rollout(goal=goal, dt=0.01, until=10 * dmp.tau)
    assert np.abs(np.linalg.norm(traj.quaternions, axis=1) - 1.0).max() <= 1e-9
    assert np.degrees(quat_angle(traj.quaternions[-1], goal.quaternion)) <= 1e-6


def test_temporal_scaling_gives_the_same_path_at_half_the_speed(dmp):
    normal = dmp.rollout()
    slow = dmp.rollout(duration=2 * dmp.tau)
    assert slow.times[-1] == pytest.approx(2 * dmp.tau)
    # The slow rollout at time 2t is where the normal one is at time t.
    positions = slow.positions[::2]
    assert position_rmse(positions, normal.positions) <= 1e-6
    assert angle_rmse_deg(slow.quaternions[::2], normal.quaternions) <= 1e-4
    assert np.allclose(slow.velocities[::2], normal.velocities / 2, atol=1e-5)
    assert np.allclose(slow.angular_velocities[::2], normal.angular_velocities / 2, atol=1e-5)


def test_velocities_are_the_derivatives_of_the_rollout(dmp):
    traj = dmp.rollout()
    numeric = np.gradient(traj.positions, traj.times, axis=0)
    assert np.abs(numeric - traj.velocities)[2:-2].max() <= 1e-5
    step = quat_multiply(traj.quaternions[2:], traj.quaternions[:-2] * [1, -1, -1, -1])
    omega = 2 * step[:, 1:] / (traj.times[2:] - traj.times[:-2])[:, None]
    assert np.abs(omega - traj.angular_velocities[1:-1]).max() <= 1e-4


def test_noisy_kinesthetic_demonstration_is_not_amplified():
    """1 kHz data with 0.1 mm and 0.05° sensor noise: the rollout stays near the clean motion."""
    rng = np.random.default_rng(3)
    clean = synthetic_demonstration(rng, duration=4.0, n_samples=4001)
    sigma_position, sigma_angle = 1e-4, np.radians(0.05)
    noisy_positions = clean.positions + rng.normal(0, sigma_position, clean.positions.shape)
    wobble = quat_exp(rng.normal(0, sigma_angle / 2, (clean.times.size, 3)))
    noisy_quaternions = quat_multiply(wobble, clean.quaternions)
    traj = PoseDMP.fit(clean.times, noisy_positions, noisy_quaternions).rollout()
    clean_traj = PoseDMP.fit(clean.times, clean.positions, clean.quaternions).rollout()
    # Errors below the noise itself (each sample is off by ≈ √3 σ).
    assert position_rmse(traj.positions, clean.positions) <= 0.5 * sigma_position
    assert angle_rmse_deg(traj.quaternions, clean.quaternions) <= 0.5 * np.degrees(sigma_angle)
    # No noise in the derivatives: accelerations as smooth as those of the clean fit (the
    # difference left comes from the rollout starting at the noisy first sample).
    acceleration = np.gradient(traj.velocities, traj.times, axis=0)
    clean_acceleration = np.gradient(clean_traj.velocities, clean_traj.times, axis=0)
    assert rms(acceleration - clean_acceleration) <= 0.2 * rms(clean_acceleration)


def test_batch_matches_single_rollouts(dmp, demo, rng):
    goals = [moved_goal(demo, rng) for _ in range(4)]
    starts = np.array([[*demo.positions[0] + rng.normal(0, 0.01, 3), *demo.quaternions[0]]] * 4)
    batch = dmp.rollout_batch(starts, goals, until=5.0)
    assert batch.positions.shape == (4, batch.times.size, 3)
    assert batch.quaternions.shape == (4, batch.times.size, 4)
    for i, goal in enumerate(goals):
        single = dmp.rollout(Pose.from_array(starts[i]), goal, until=5.0)
        # One movement and a batch of them take different BLAS kernels: agree to 1e-12 m.
        np.testing.assert_allclose(single.positions, batch.positions[i], rtol=0, atol=1e-12)
        np.testing.assert_allclose(single.quaternions, batch.quaternions[i], rtol=0, atol=1e-12)


def test_batch_broadcasts_one_start_to_many_goals(dmp, demo, rng):
    goals = np.stack([moved_goal(demo, rng).as_array() for _ in range(3)])
    batch = dmp.rollout_batch(None, goals)
    assert batch.positions.shape[0] == 3
    assert np.allclose(batch.positions[:, 0], demo.positions[0])


def test_save_and_load_round_trip(dmp, tmp_path, demo, rng):
    path = tmp_path / "skill" / "dmp.json"
    dmp.save(path)
    document = json.loads(path.read_text())
    assert document["format"] == "hrca.dmp.pose"
    assert document["version"] == 1
    loaded = PoseDMP.load(path)
    for part in ("position", "orientation"):  # stored values come back as they were
        weights = getattr(loaded, part).forcing.weights
        assert weights.flags.c_contiguous
        assert getattr(dmp, part).forcing.weights.flags.c_contiguous
        np.testing.assert_array_equal(weights, getattr(dmp, part).forcing.weights)
    goal = moved_goal(demo, rng)
    again, original = loaded.rollout(goal=goal), dmp.rollout(goal=goal)
    np.testing.assert_allclose(again.positions, original.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(again.quaternions, original.quaternions, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.update(format="something.else"), "has format 'something.else'"),
        (lambda d: d.update(version=99), "version 99"),
        (lambda d: d["position"].pop("weights"), "missing field 'weights'"),
        (lambda d: d["orientation"]["weights"].pop(), r"weights must have shape \(50, 3\)"),
        (lambda d: d["position"].update(tau=-1.0), "tau must be a finite number > 0"),
        (lambda d: d["position"]["settings"].update(colour=1), "unknown DMP settings"),
    ],
)
def test_broken_files_say_what_is_wrong(dmp, tmp_path, edit, message):
    document = dmp.to_dict()
    edit(document)
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=message):
        PoseDMP.load(path)


def test_a_file_that_is_not_json_is_rejected(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"format": "hrca.dmp.pose", "vers')
    with pytest.raises(FileFormatError, match="not a valid JSON file"):
        PoseDMP.load(path)


def test_a_nan_in_a_file_is_rejected(dmp, tmp_path):
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(dmp.to_dict()).replace('"tau": 4.0', '"tau": NaN', 1))
    with pytest.raises(FileFormatError, match="tau"):
        PoseDMP.load(path)


def bad(demo, **changes):
    arguments = {
        "times": demo.times,
        "positions": demo.positions,
        "quaternions": demo.quaternions,
    }
    arguments.update(changes)
    return arguments


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"times": np.linspace(0, 1, 30)}, "30 samples, fewer than the 50 basis functions"),
        ({"times": np.r_[0.0, 2.0, np.linspace(1, 4, 1998)]}, "strictly increasing"),
        ({"times": np.zeros(2000)}, "strictly increasing"),
        ({"times": np.linspace(0, 4e-12, 2000)}, "median sample step is 2e-15 s, below 1e-06 s"),
        ({"positions": np.full((2000, 3), np.nan)}, "positions holds NaN or Inf"),
        ({"quaternions": np.r_[np.full((1, 4), np.inf), np.ones((1999, 4))]}, "NaN or Inf"),
        ({"quaternions": np.zeros((2000, 4))}, "zero norm"),
        ({"positions": np.zeros((1999, 3))}, r"positions must have shape \(2000, n\)"),
        ({"positions": np.zeros((2000, 2))}, r"positions must have shape \(T, 3\)"),
        ({"quaternions": np.zeros((2000, 3))}, r"quaternions must have shape \(2000, 4\)"),
        ({"times": "soon"}, "times must be numeric"),
    ],
)
def test_degenerate_input_gets_a_clear_error(demo, changes, message):
    with pytest.raises(InvalidInputError, match=message):
        PoseDMP.fit(**bad(demo, **changes))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"until": 1.0}, "until must be ≥ duration"),
        ({"duration": 0.0}, "duration must be a finite number > 0"),
        ({"dt": -0.1}, "dt must be a finite number > 0"),
        ({"dt": 10.0}, "dt must not exceed the duration"),
        ({"goal": np.zeros(7)}, "goal must be a Pose or None"),
    ],
)
def test_bad_rollout_arguments_get_a_clear_error(dmp, kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        dmp.rollout(**kwargs)


def test_bad_batch_arguments_get_a_clear_error(dmp):
    with pytest.raises(InvalidInputError, match=r"\(7,\) or \(B, 7\)"):
        dmp.rollout_batch(np.zeros((2, 6)))
    with pytest.raises(InvalidInputError, match="batch sizes differ"):
        dmp.rollout_batch(
            np.tile(dmp.start.as_array(), (2, 1)), np.tile(dmp.goal.as_array(), (3, 1))
        )


def test_unknown_options_name_the_valid_ones(demo):
    with pytest.raises(InvalidInputError, match="valid options are"):
        PoseDMP.fit(demo.times, demo.positions, demo.quaternions, alpah_z=3.0)
    with pytest.raises(InvalidInputError, match="n_basis must be an integer ≥ 6"):
        DMPSettings(n_basis=3)


@pytest.mark.parametrize("dt", [0.02, 0.1, 0.4])
def test_a_coarse_output_step_samples_the_same_motion(dmp, demo, rng, dt):
    goal = moved_goal(demo, rng)
    fine = dmp.rollout(goal=goal, dt=0.0004, until=5.0)
    coarse = dmp.rollout(goal=goal, dt=dt, until=5.0)
    at = np.searchsorted(fine.times, coarse.times - 1e-9)
    assert np.allclose(fine.times[at], coarse.times, atol=1e-9)
    assert np.abs(fine.positions[at] - coarse.positions).max() <= 1e-6
    assert np.degrees(quat_angle(fine.quaternions[at], coarse.quaternions).max()) <= 1e-4
