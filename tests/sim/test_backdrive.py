"""The native teach mode in the twin: friction holds the arm below the breakaway force that
the model predicts, lets it go above it, and exit() gives the servos back."""

import mujoco
import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.geometry import quat_rotate
from hrca.sim.backdrive import BackdriveMode
from hrca.sim.drive_train import DRIVE_TRAIN, DriveTrain


def tool_jacobian(cell, up: float = 0.0) -> np.ndarray:
    """(6, 6) Jacobian of the tool point `up` [m] up the bolt's axis from the TCP, base
    frame, linear rows first."""
    m, d = cell.model, cell.data
    tool = cell.tool_pose()
    point = tool.position + quat_rotate(tool.quaternion, [0.0, 0.0, -up])
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jac(m, d, jacp, jacr, point, cell.gripper_body)
    return np.vstack((jacp[:, :6], jacr[:, :6]))


def displacement(cell, force, duration: float) -> float:
    """From home at rest, push with `force` (3,) [N] for `duration` [s]; tool travel [m]."""
    cell.reset()
    start = cell.tool_pose().position
    cell.push(np.asarray(force, dtype=float))
    cell.advance(duration)
    return float(np.linalg.norm(cell.tool_pose().position - start))


def test_moving_the_tool_needs_about_50_newtons_in_the_home_pose(cell):
    """The paper's operators needed more than 50 N in the native teach mode: translating the
    tool takes ≈ 50–80 N here, and held at the gripper body (0.2 m up the tool, where the
    simulated person holds it) no joint slips below 38 N."""
    at_tip, at_grip = tool_jacobian(cell), tool_jacobian(cell, 0.2)
    for direction in np.eye(3):
        assert DRIVE_TRAIN.translation_force(at_tip, direction) > 48.0
        assert DRIVE_TRAIN.breakaway_force(at_grip, direction) > 35.0
        assert DRIVE_TRAIN.translation_force(at_tip, direction) >= (
            DRIVE_TRAIN.breakaway_force(at_tip, direction)
        )
    assert DRIVE_TRAIN.armature == pytest.approx(
        np.square(DRIVE_TRAIN.gear_ratio) * DRIVE_TRAIN.rotor_inertia
    )


def test_model_rejects_bad_input(cell):
    with pytest.raises(InvalidInputError):
        DriveTrain(coulomb=(1.0, 2.0))
    with pytest.raises(InvalidInputError):
        DriveTrain(viscous=(-1.0, 0, 0, 0, 0, 0))
    with pytest.raises(InvalidInputError):
        DRIVE_TRAIN.breakaway_force(np.eye(5), [1.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        DRIVE_TRAIN.breakaway_force(tool_jacobian(cell), [0.0, 0.0, 0.0])


def test_a_push_below_breakaway_leaves_the_tool_still_and_one_above_moves_it(cell):
    with BackdriveMode(cell):
        assert displacement(cell, [10.0, 0.0, 0.0], 1.0) < 0.001
        assert displacement(cell, [90.0, 0.0, 0.0], 0.5) > 0.01


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)])
def test_predicted_breakaway_force_matches_the_simulated_one(cell, direction):
    direction = np.array(direction)
    predicted = DRIVE_TRAIN.breakaway_force(tool_jacobian(cell), direction)
    low, high = 0.5 * predicted, 1.5 * predicted
    with BackdriveMode(cell):
        assert displacement(cell, low * direction, 0.3) < 0.001
        assert displacement(cell, high * direction, 0.3) > 0.002
        for _ in range(6):  # bisect to ~1.5 % of the prediction
            middle = 0.5 * (low + high)
            if displacement(cell, middle * direction, 0.3) > 0.002:
                high = middle
            else:
                low = middle
    assert 0.5 * (low + high) == pytest.approx(predicted, rel=0.2)


def test_exit_restores_the_servos_holding_where_the_arm_is(cell):
    model = cell.model
    before = {
        name: getattr(model, name).copy()
        for name in (
            "actuator_gainprm",
            "actuator_biasprm",
            "dof_frictionloss",
            "dof_damping",
            "dof_armature",
            "dof_solref",
            "dof_solimp",
        )
    }
    mode = BackdriveMode(cell)
    mode.enter()
    assert mode.active
    assert np.all(model.actuator_gainprm[:6, 0] == 0.0)
    assert model.dof_frictionloss[:6] == pytest.approx(DRIVE_TRAIN.coulomb)
    cell.push([90.0, 0.0, 0.0])
    cell.advance(0.2)
    cell.push(np.zeros(3))
    cell.advance(0.5)
    mode.exit()
    assert not mode.active
    for name, value in before.items():
        assert np.array_equal(getattr(model, name), value), name
    held = cell.tool_pose().position
    cell.push([20.0, 0.0, 0.0])
    cell.advance(0.5)
    assert np.linalg.norm(cell.tool_pose().position - held) < 0.001
