"""The KTC law and its wrench pipeline and safety limits, on synthetic wrenches."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hrca.control.admittance import (
    AdmittanceController,
    ControlFrame,
    KTCGains,
    Limit,
    SafetyLimits,
    Stop,
    ToolLoad,
    tool_weight,
)
from hrca.errors import InvalidInputError
from hrca.geometry import (
    Pose,
    quat_angle,
    quat_conjugate,
    quat_exp,
    quat_multiply,
    quat_rotate,
)

PERIOD = 0.0035
DOWN = np.array([0.0, 1.0, 0.0, 0.0])
SENSOR = Pose([0.0, 0.0, -0.145])  # sensor face 145 mm above the TCP, axes as the tool's
START = Pose([0.45, 0.0, 0.30], DOWN)
NO_FILTER = {"cutoff_hz": None, "deadband": (0.0, 0.0)}


def controller(gains=None, limits=None, load=None):
    c = AdmittanceController(gains or KTCGains(), limits or SafetyLimits(), PERIOD, SENSOR, load)
    c.reset(START)
    return c


def run(c, wrench, steps, pose=START, age=0.001, saturated=False):
    """Feed the same sensor wrench for `steps` cycles; the robot follows the commands."""
    result = None
    for _ in range(steps):
        result = c.step(pose, np.asarray(wrench, float), age, saturated)
        pose = result.command
    return result


def sensor_wrench(force_base, torque_base=(0, 0, 0), pose=START):
    """What the sensor reads (sensor frame) for a push at the TCP given in the base frame."""
    q = quat_conjugate(pose.quaternion)
    force = quat_rotate(q, force_base)
    torque = quat_rotate(q, torque_base) - np.cross(SENSOR.position, force)
    return np.concatenate((force, torque))


def test_step_response_is_velocity_plus_compliant_offset():
    gains = KTCGains(dofs=(True, True, True, False, False, False), **NO_FILTER)
    c = controller(gains, SafetyLimits(speed=10.0, acceleration=1e3))
    force = np.array([5.0, 0.0, 0.0])
    first = run(c, sensor_wrench(force), 1)
    later = run(c, sensor_wrench(force), 99, pose=first.command)
    velocity = gains.accommodation[0] * 5.0  # Ka f [m/s]
    offset = 5.0 / gains.stiffness[0]  # Ks⁻¹ f [m]
    expected = START.position[0] + offset + velocity * PERIOD * 100
    assert later.command.position[0] == pytest.approx(expected, rel=1e-6)
    assert later.command.position[1:] == pytest.approx(START.position[1:], abs=1e-12)
    assert quat_angle(later.command.quaternion, DOWN) < 1e-12
    # Let go: it springs back by the compliant offset and stays.
    released = run(c, np.zeros(6), 50, pose=later.command)
    assert released.command.position[0] == pytest.approx(expected - offset, rel=1e-6)


def test_rotation_is_updated_on_so3():
    gains = KTCGains(dofs=(False, False, False, True, True, True), **NO_FILTER)
    c = controller(gains, SafetyLimits(angular_speed=10, angular_acceleration=1e4))
    torque = np.array([0.0, 0.0, 0.5])  # base z
    result = run(c, sensor_wrench(np.zeros(3), torque), 200)
    q = result.command.quaternion
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-12)
    # Pure rotation about base z: the tool's axis stays vertical.
    axis = quat_multiply(q, quat_multiply([0, 0, 0, 1], q * [1, -1, -1, -1]))[1:]
    assert axis == pytest.approx([0.0, 0.0, -1.0], abs=1e-9)
    assert result.command.position == pytest.approx(START.position, abs=1e-12)


def test_in_the_tool_frame_a_torque_turns_the_tool_about_its_own_axes():
    """A torque about the tool's z (the bolt's axis), starting tilted: the tool turns about
    that axis, which stays where it was, and the TCP does not move."""
    gains = KTCGains(frame=ControlFrame.TOOL, dofs=(False,) * 3 + (True,) * 3, **NO_FILTER)
    c = controller(gains, SafetyLimits(angular_speed=10, angular_acceleration=1e4))
    tilted = Pose(START.position, quat_multiply(quat_exp([0.2, -0.1, 0.0]), DOWN))
    c.reset(tilted)
    result = run(c, np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5]), 200, pose=tilted)
    before = quat_rotate(tilted.quaternion, [0.0, 0.0, 1.0])
    after = quat_rotate(result.command.quaternion, [0.0, 0.0, 1.0])
    assert_allclose(after, before, rtol=0, atol=1e-9)
    turned = 0.5 / gains.stiffness[5] + gains.accommodation[5] * 0.5 * PERIOD * 200  # [rad]
    assert quat_angle(result.command.quaternion, tilted.quaternion) == pytest.approx(
        turned, rel=1e-9
    )
    assert_allclose(result.command.position, tilted.position, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    ("dofs", "moving"),
    [
        ((True, True, True, False, False, False), [0, 1, 2]),
        ((True, True, False) + (False,) * 3, [0, 1]),
    ],
)
def test_dof_masks_hold_the_locked_axes(dofs, moving):
    gains = KTCGains(dofs=dofs, **NO_FILTER)
    c = controller(gains)
    result = run(c, sensor_wrench([3.0, -2.0, 4.0], [0.2, 0.1, -0.3]), 100)
    moved = result.command.position - START.position
    for axis in range(3):
        assert (abs(moved[axis]) > 1e-4) == (axis in moving)
    assert quat_angle(result.command.quaternion, DOWN) < 1e-12


def test_tool_frame_follows_the_tool_axes():
    gains = KTCGains(frame=ControlFrame.TOOL, dofs=(True,) * 3 + (False,) * 3, **NO_FILTER)
    c = controller(gains)
    # Push along the tool's z (the bolt's axis), which points down in the base.
    result = run(c, np.array([0.0, 0.0, 5.0, 0.0, 0.0, 0.0]), 100)
    moved = result.command.position - START.position
    assert moved[2] < -1e-3
    assert np.abs(moved[:2]).max() < 1e-12


def test_speed_is_capped_at_the_reduced_speed():
    c = controller(KTCGains(**NO_FILTER))
    result = run(c, sensor_wrench([100.0, 0.0, 0.0]), 100)
    assert Limit.SPEED in result.limits
    speeds = []
    pose = result.command
    for _ in range(50):
        step = c.step(pose, sensor_wrench([100.0, 0.0, 0.0]), 0.001, False)
        speeds.append(np.linalg.norm(step.command.position - pose.position) / PERIOD)
        pose = step.command
    assert max(speeds) <= 0.25 + 1e-9


def test_acceleration_is_capped():
    c = controller(KTCGains(**NO_FILTER))
    first = c.step(START, sensor_wrench([60.0, 0.0, 0.0]), 0.001, False)
    assert Limit.ACCELERATION in first.limits
    assert np.linalg.norm(first.command.position - START.position) <= 2.0 * PERIOD**2 + 1e-12


def test_workspace_box_clamps_the_command():
    limits = SafetyLimits(workspace=((0.0, -1.0, 0.29), (1.0, 1.0, 1.0)))
    c = controller(KTCGains(**NO_FILTER), limits)
    result = run(c, sensor_wrench([0.0, 0.0, -20.0]), 300)
    assert result.command.position[2] == pytest.approx(0.29)
    assert Limit.WORKSPACE in result.limits


@pytest.mark.parametrize(
    ("wrench", "age", "saturated", "reason"),
    [
        (np.array([0, 0, 200.0, 0, 0, 0]), 0.001, False, Stop.FORCE_LIMIT),
        (np.array([0, 0, 0, 0, 0, 20.0]), 0.001, False, Stop.FORCE_LIMIT),
        (np.zeros(6), 0.5, False, Stop.STALE_READING),
        (np.zeros(6), 0.001, True, Stop.SATURATED_READING),
        (np.array([np.nan, 0, 0, 0, 0, 0]), 0.001, False, Stop.NAN_INPUT),
    ],
)
def test_each_safety_stop_holds_and_latches(wrench, age, saturated, reason):
    c = controller(KTCGains(**NO_FILTER))
    moving = run(c, sensor_wrench([5.0, 0.0, 0.0]), 20)
    stopped = c.step(moving.command, wrench, age, saturated)
    assert reason in stopped.stop
    assert stopped.command.distance(moving.command) == (0.0, 0.0)
    # Latched: a good reading afterwards does not restart it.
    again = c.step(stopped.command, sensor_wrench([5.0, 0.0, 0.0]), 0.001, False)
    assert reason in again.stop
    assert again.command.distance(moving.command) == (0.0, 0.0)
    c.reset(again.command)
    assert c.stopped == Stop.NONE


def test_nan_in_the_pose_holds():
    c = controller()
    bad = Pose.trusted(np.array([np.nan, 0, 0]), DOWN)
    result = c.step(bad, np.zeros(6), 0.001, False)
    assert Stop.NAN_INPUT in result.stop
    assert np.all(np.isfinite(result.command.position))


@pytest.mark.parametrize("later", [False, True], ids=["at-construction", "set_load"])
def test_gravity_compensation_removes_a_known_tool_load(later):
    load = ToolLoad(0.93, np.array([0.002, -0.001, 0.06]))
    c = controller(KTCGains(**NO_FILTER), load=None if later else load)
    if later:
        c.set_load(load)
    tilted = Pose(START.position, quat_multiply(quat_exp([0.2, -0.1, 0.0]), DOWN))
    c.reset(tilted)
    weight = tool_weight(
        np.r_[load.mass, load.centre_of_mass], tilted.quaternion, SENSOR.quaternion
    )
    result = run(c, weight, 100, pose=tilted)
    assert np.abs(result.wrench).max() < 1e-9
    assert result.command.distance(tilted)[0] < 1e-12


def test_taring_blends_in_without_a_jump():
    gains = KTCGains(dofs=(True,) * 3 + (False,) * 3, **NO_FILTER)
    c = controller(gains)
    bias = np.array([3.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    drifting = run(c, bias, 10)
    assert drifting.wrench[0] == pytest.approx(3.0, abs=1e-9)  # tool x is base x here
    c.tare(bias, drifting.command)
    forces = [c.step(drifting.command, bias, 0.001, False).wrench[0] for _ in range(1000)]
    assert abs(forces[-1]) < 0.01
    assert np.abs(np.diff(forces)).max() < 0.05  # no jump: at most 1.7 % of the bias per step


def test_a_tare_survives_reset():
    """Teaching tares at rest, then `run_teaching` resets the controller at the start pose:
    the bias must still be subtracted (else the person fights the sensor's bias)."""
    c = controller(KTCGains(**NO_FILTER))
    bias = np.array([-1.5, -4.0, 1.2, 0.03, -0.02, 0.01])
    c.tare(bias, START)
    c.reset(START)
    result = run(c, bias, 5)
    assert np.abs(result.wrench).max() < 1e-12
    assert result.command.distance(START)[0] < 1e-12


def test_a_force_setpoint_on_z_presses_until_the_surface_pushes_back():
    """Force control on z against a spring-like board 10 mm below: the tool descends until
    the board pushes back with the setpoint, then stays. The z axis is stiff with a small
    accommodation (Ka·T·k < 1 keeps the loop stable against a stiff surface)."""
    gains = KTCGains(
        stiffness=(2000.0, 2000.0, 1e6, 60.0, 60.0, 60.0),
        accommodation=(0.012, 0.012, 0.005, 0.25, 0.25, 0.25),
        setpoint=(0.0, 0.0, 5.0, 0.0, 0.0, 0.0),
        **NO_FILTER,
    )
    c = controller(gains)
    board, stiffness = START.position[2] - 0.010, 20000.0  # [m], [N/m]
    pose = START
    for _ in range(3000):
        push = stiffness * max(0.0, board - pose.position[2])  # board on the tool, up (+z)
        wrench = np.array([0.0, 0.0, -push, 0.0, 0.0, 0.0])  # sensor z is base −z here
        pose = c.step(pose, wrench, 0.001, False).command
    assert stiffness * (board - pose.position[2]) == pytest.approx(5.0, abs=0.01)
    assert np.linalg.norm(pose.position[:2] - START.position[:2]) < 1e-9


def test_low_pass_and_deadband_quiet_sensor_noise():
    rng = np.random.default_rng(0)
    c = controller(KTCGains())
    pose = START
    for _ in range(500):
        noise = np.concatenate((rng.normal(0, 0.3, 3), rng.normal(0, 0.01, 3)))
        step = c.step(pose, noise, 0.001, False)
        pose = step.command
    assert pose.distance(START)[0] < 1e-4


def test_bad_gains_are_refused():
    with pytest.raises(InvalidInputError, match="stiffness must be > 0"):
        KTCGains(stiffness=(0.0,) * 6)
    with pytest.raises(InvalidInputError, match="Nyquist"):
        AdmittanceController(KTCGains(cutoff_hz=500.0), SafetyLimits(), PERIOD, SENSOR)
