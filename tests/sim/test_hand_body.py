"""The worker's hand in the twin: in the model only when asked for, seen by the camera,
touching nothing, moving along its path, carrying the bar in; and the worker that moves it."""

import mujoco
import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_angle
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.hand_body import (
    HAND_NAME,
    HandGeometry,
    HandPath,
    SimHand,
    first_clear,
    pointing_pose,
    segment_box_distance,
)
from hrca.sim.model import cell_model
from hrca.sim.pedal import SimStepSignal
from hrca.sim.robot import SimRobot
from hrca.sim.scene import sample_scene
from hrca.sim.worker import HandMotion, SimulatedWorker

SCENE = sample_scene(1000)
SHOULDER = HandMotion().shoulder
#: A box above the bar, like the scene signal's insertion zone.
LOW, HIGH = np.array([0.33, -0.17, 0.135]), np.array([0.67, 0.17, 0.30])


@pytest.fixture(scope="module")
def hand_cell() -> SimCell:
    return SimCell(SCENE, hand=HandGeometry())


def test_the_hand_is_one_more_mocap_body_after_the_others_and_changes_no_physics_numbers():
    plain, with_hand = cell_model(SCENE), cell_model(SCENE, hand=HandGeometry())
    names = [with_hand.body(i).name for i in range(with_hand.nbody)]
    assert names == [plain.body(i).name for i in range(plain.nbody)] + [HAND_NAME]
    assert with_hand.body(HAND_NAME).mocapid[0] == 1  # the spring's target stays mocap 0
    assert (with_hand.nq, with_hand.nv, with_hand.nu) == (plain.nq, plain.nv, plain.nu)
    hand_geoms = np.flatnonzero(with_hand.geom_bodyid == with_hand.body(HAND_NAME).id)
    assert len(hand_geoms) == len(HandGeometry().capsules()) == with_hand.ngeom - plain.ngeom
    assert not with_hand.geom_contype[hand_geoms].any()
    assert not with_hand.geom_conaffinity[hand_geoms].any()
    # the same extent, so the renderer's clipping planes and depth are the same
    assert with_hand.stat.extent == plain.stat.extent
    assert with_hand.stat.meaninertia == plain.stat.meaninertia


def test_a_hand_sweeping_through_the_tool_does_not_disturb_the_robot():
    def joints(hand: bool) -> np.ndarray:
        cell = SimCell(SCENE, hand=HandGeometry() if hand else None)
        if hand:
            tool = cell.tool_pose()
            along = np.array([1.0, 0.0, 0.0])
            path = HandPath(pointing_pose(tool.position + 0.3 * along, SHOULDER, 0.0))
            path.move(pointing_pose(tool.position - 0.2 * along, SHOULDER, 0.0), 0.3)
            SimHand(cell).follow(path)
        trajectory = []
        with SimRobot(cell) as robot:
            start = robot.state().tool
            for k in range(100):
                goal = Pose(start.position - [0.0, 0.0, 0.0005 * k], start.quaternion)
                trajectory.append(robot.command(goal).joints)
        return np.array(trajectory)

    np.testing.assert_array_equal(joints(True), joints(False))  # same path: bit for bit


def test_the_camera_sees_the_hand_closer_than_the_scene_where_it_is(hand_cell):
    hand = SimHand(hand_cell)
    palm = SCENE.T_base_bar.transform([0.085, 0.0, 0.03])
    with SimRGBDCamera(hand_cell, np.random.default_rng(0)) as camera:
        hand.move_to(pointing_pose([0.85, 0.30, 0.22], SHOULDER, 20.0))
        empty = camera.capture()
        hand.move_to(pointing_pose(palm, SHOULDER, 20.0))
        seen = camera.capture()
    hand_ids = np.flatnonzero(hand_cell.model.geom_bodyid == hand_cell.model.body(HAND_NAME).id)
    assert not np.isin(empty.extras["segmentation"], hand_ids).any()  # out of view at rest
    on_hand = np.isin(seen.extras["segmentation"], hand_ids)
    assert on_hand.sum() > 5000
    closer = seen.extras["depth_true"][on_hand] < empty.extras["depth_true"][on_hand] - 0.01
    assert closer.mean() > 0.99  # in front of the table and the bar
    # where the palm is, depth says so: the palm's centre 2 cm (its radius) behind its top
    centre = seen.T_base_camera.inverse().transform(palm)
    u, v = np.round(seen.intrinsics.project(centre)).astype(int)
    assert on_hand[v, u]
    assert seen.depth[v, u] == pytest.approx(centre[2], abs=0.03)


def test_the_bar_goes_with_the_hand_and_is_set_down_exactly_in_place(hand_cell):
    hand = SimHand(hand_cell)
    model, bar = hand_cell.model, hand_cell.model.body("bar").id
    placed = model.body_pos[bar].copy(), model.body_quat[bar].copy()
    grasp = pointing_pose(SCENE.T_base_bar.transform([0.085, 0.0, 0.03]), SHOULDER, 20.0)
    hand.move_to(grasp)
    hand.carry_bar(grasp.inverse() @ SCENE.T_base_bar)
    assert hand.carrying
    shift = np.array([0.3, 0.25, 0.1])
    hand.move_to(Pose(grasp.position + shift, grasp.quaternion))
    np.testing.assert_allclose(model.body_pos[bar], placed[0] + shift, atol=1e-12)
    mujoco.mj_kinematics(model, hand_cell.data)
    np.testing.assert_allclose(hand_cell.data.xpos[bar], placed[0] + shift, atol=1e-12)
    hand.set_bar_down()
    assert not hand.carrying
    assert model.body_pos[bar].tolist() == placed[0].tolist()  # bit for bit: the same physics
    assert model.body_quat[bar].tolist() == placed[1].tolist()


def test_a_cell_without_a_hand_has_no_simulated_hand():
    with pytest.raises(InvalidInputError, match="no hand"):
        SimHand(SimCell(SCENE))


def test_a_path_moves_with_minimum_jerk_and_stays():
    a = Pose([0.0, 0.0, 0.0])
    b = Pose([0.2, 0.0, 0.0], [np.cos(0.5), 0.0, 0.0, np.sin(0.5)])  # 1 rad about z
    path = HandPath(a, time=1.0)
    assert path.stay(0.5) == 1.5
    assert path.move(b, 2.0) == 3.5
    assert path.stay_until(3.0) == 3.5  # already later: no stay
    assert path.pose(0.0) is a
    assert path.pose(1.2) is a
    middle = path.pose(2.5)  # halfway: s = 1/2
    np.testing.assert_allclose(middle.position, [0.1, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(quat_angle(middle.quaternion, a.quaternion), 0.5, atol=1e-12)
    quarter = path.pose(2.0)  # u = 1/4: s = 10/64 − 15/256 + 6/1024
    np.testing.assert_allclose(quarter.position[0], 0.2 * (0.15625 - 0.05859375 + 0.005859375))
    np.testing.assert_allclose(path.pose(9.0).position, b.position, atol=1e-12)
    assert path.still(1.2)
    assert not path.still(2.5)
    assert path.still(9.0)
    with pytest.raises(InvalidInputError, match="duration must be > 0"):
        path.move(a, 0.0)


@pytest.mark.parametrize("seed", range(5))
def test_the_distance_from_a_segment_to_a_box_is_exact(seed):
    rng = np.random.default_rng(seed)
    low, high = np.array([-0.1, -0.2, 0.0]), np.array([0.1, 0.2, 0.3])
    for _ in range(40):
        a, b = rng.uniform(-0.6, 0.6, 3), rng.uniform(-0.6, 0.6, 3)
        points = a + np.linspace(0.0, 1.0, 20001)[:, None] * (b - a)
        sampled = np.linalg.norm(points - np.clip(points, low, high), axis=1).min()
        # sampled at 1/20000 of the segment: at most its length / 40000 above the truth
        exact = segment_box_distance(a, b, low, high)
        assert exact <= sampled + 1e-12
        assert exact >= sampled - np.linalg.norm(b - a) / 40000 - 1e-12


def test_the_distance_of_simple_segments():
    low, high = np.zeros(3), np.ones(3)
    assert segment_box_distance([2, 0.5, 0.5], [3, 0.5, 0.5], low, high) == pytest.approx(1.0)
    assert segment_box_distance([-1, -1, 0.5], [2, 2, 0.5], low, high) == 0.0  # crosses it
    assert segment_box_distance([0.5, 0.5, 2], [0.5, 0.5, 2], low, high) == pytest.approx(1.0)
    corner = segment_box_distance([2, 2, 2], [2, 2, 3], low, high)
    assert corner == pytest.approx(np.sqrt(3.0))


def test_the_hand_leaves_a_box_when_its_nearest_capsule_does(hand_cell):
    hand = SimHand(hand_cell)
    geometry = HandGeometry()
    # pointing along −x at the box's +x face: the fingertips lead
    inside = Pose([0.60, 0.0, 0.20], [0.0, 0.0, 0.0, 1.0])
    path = HandPath(inside, time=0.0)
    path.move(Pose([1.0, 0.0, 0.20], [0.0, 0.0, 0.0, 1.0]), 1.0)
    leaves = first_clear(hand, path, 0.0, LOW, HIGH)
    tip = geometry.palm_length / 2 + geometry.palm_radius / 2
    tip += geometry.finger_length * np.cos(np.radians(geometry.finger_bend_deg))
    tip += geometry.finger_radius  # ahead of the palm's centre along −x (base)
    fingertips = path.pose(leaves).position[0] - tip
    # bisected to 0.1 ms: just out, by less than 0.1 ms at the peak speed (0.75 m/s)
    assert HIGH[0] < fingertips < HIGH[0] + 1e-4 * 0.75
    assert hand.clearance(LOW, HIGH, path.pose(leaves - 0.001)) <= 0.0
    assert first_clear(hand, path, 0.99, LOW, HIGH) == 0.99  # already out
    stuck = HandPath(inside)
    assert first_clear(hand, stuck, 0.0, LOW, HIGH) is None


def test_the_hand_rests_and_looks_aside_out_of_the_zone_and_works_in_it(hand_cell):
    hand, m = SimHand(hand_cell), HandMotion()
    wider = np.array([0.12, 0.12, 0.0])  # the scene signal's 12 cm margin around it
    for palm in (m.rest, m.aside):
        pose = pointing_pose(palm, m.shoulder, m.pitch_deg)
        assert hand.clearance(LOW, HIGH, pose) > 0.12
        assert hand.clearance(LOW - wider, HIGH + wider, pose) > 0.01  # out of it, by a cm
    place = pointing_pose(SCENE.T_base_bar.transform(m.bar_grasp), m.shoulder, m.pitch_deg)
    assert hand.clearance(LOW, HIGH, place) < 0.0


def _worker(seed: int, cell: SimCell | None = None):
    cell = cell or SimCell(SCENE, hand=HandGeometry())
    pedal = SimStepSignal(cell)
    hand = SimHand(cell)
    worker = SimulatedWorker(cell, pedal, hand=hand, rng=stream(seed, Stream.WORKER))
    return cell, pedal, hand, worker


def test_the_worker_carries_the_bar_in_and_presses_no_pedal():
    cell, pedal, hand, worker = _worker(3)
    bar = cell.model.body("bar").id
    assert hand.carrying
    assert hand.clearance(LOW, HIGH) > 0.0  # at rest, the bar with it, out of the zone
    assert np.linalg.norm(cell.model.body_pos[bar] - SCENE.T_base_bar.position) > 0.2
    worker.on_step("wait_for_bar")
    done = worker.finished["wait_for_bar"]
    cell.advance_to(done)
    assert not hand.carrying
    assert cell.model.body_pos[bar].tolist() == SCENE.T_base_bar.position.tolist()
    assert hand.clearance(LOW, HIGH) <= 0.0  # still at the bar when done
    cell.advance_to(worker.path.end + 0.01)
    assert hand.clearance(LOW, HIGH) > 0.0  # back at rest
    assert pedal.poll() is None


def test_in_hold_the_hand_pushes_and_twists_only_while_at_the_bolt():
    cell, _, _, worker = _worker(4)
    worker.on_step("wait_for_bar")
    cell.advance_to(worker.path.end)
    pushes = []
    cell.on_step(lambda: pushes.append((cell.time, np.linalg.norm(cell._push[:3]))))
    worker.on_step("hold")
    arrived = worker._assembling_since
    cell.advance_to(worker.path.end)
    times, force = np.array(pushes).T
    assert force[times < arrived].max() == 0.0  # nothing before the hand is there
    assert force.max() == pytest.approx(worker.params.bar_force)
    assert force[-1] == 0.0
    assert worker.finished["hold"] >= arrived + worker._forces.press_time


def test_the_worker_draws_its_timing_from_its_own_stream():
    def timing(seed):
        worker = _worker(seed)[3]
        worker.on_step("wait_for_bar")
        return worker.finished["wait_for_bar"], worker.behaviour["wait_for_bar"]

    assert timing(5) == timing(5)  # same seed, same path: exact
    assert len({timing(seed)[0] for seed in range(5)}) == 5


def test_a_worker_with_a_hand_needs_a_random_stream(hand_cell):
    with pytest.raises(InvalidInputError, match=r"needs a numpy\.random\.Generator"):
        SimulatedWorker(hand_cell, SimStepSignal(hand_cell), hand=SimHand(hand_cell))
