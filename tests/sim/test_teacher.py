"""The simulated operator: inserts the bolt through a compliant robot, pushes no harder than
is comfortable, trembles at 8–12 Hz, is reproducible from its seed, and pushes harder (without
running ahead) when the robot resists."""

import numpy as np
import pytest

from hrca.devices import RobotMode
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.sim.backdrive import BackdriveMode
from hrca.sim.cell import SimCell
from hrca.sim.robot import SimRobot
from hrca.sim.teacher import SimulatedTeacher, TeacherParams

#: Test admittance: tool step per control cycle per newton [m/N] and per newton-metre [rad/(N·m)].
ADMITTANCE, ROTATIONAL_ADMITTANCE = 2e-4, 2e-3


def run(seed: int, controller: str, duration: float = 12.0, until_done: bool = True):
    """Drive the cell of scene `seed` with the operator of rng seed `seed` for up to
    `duration` [s]: `controller` is "admittance" (x_c = x_r + A f each cycle, the exact hand
    wrench), "stiffness" (the spring anchored at the measured pose), "hold" (position mode,
    standing still) or "backdrive" (native teach mode). Returns the operator, the cell,
    times (T,) [s], hand forces (T, 3) [N], phases (T,) and intention positions (T, 3) [m]."""
    cell = SimCell.from_seed(seed)
    T_base_hole = cell.scene.hole_poses()[cell.scene.target_hole]
    times, forces, phases, intentions = [], [], [], []
    with SimRobot(cell) as robot:
        op = SimulatedTeacher(cell, cell.tool_pose(), T_base_hole, np.random.default_rng(seed))
        if controller == "stiffness":
            robot.set_mode(RobotMode.STIFFNESS, [300.0, 300.0, 300.0, 10.0, 10.0, 10.0])
        mode = BackdriveMode(cell) if controller == "backdrive" else None
        if mode:
            mode.enter()
        while cell.time < duration and not (until_done and op.done):
            op.update()
            tool = robot.state().tool
            if controller == "admittance":
                force, torque = op.hand_force(), op.hand_torque()
                turn = quat_exp(0.5 * ROTATIONAL_ADMITTANCE * torque)
                robot.command(
                    Pose(tool.position + ADMITTANCE * force, quat_multiply(turn, tool.quaternion))
                )
            elif controller == "stiffness":
                robot.command(tool)
            else:
                cell.advance_to(cell.time + robot.period)
            times.append(cell.time)
            forces.append(op.hand_force())
            phases.append(op.phase)
            intentions.append(op.intention.position)
        if mode:
            mode.exit()
    return op, cell, np.array(times), np.array(forces), np.array(phases), np.array(intentions)


def tip_in_hole(cell) -> np.ndarray:
    """Bolt tip (3,) [m] in the target hole's frame (z out of the bar)."""
    T_base_hole = cell.scene.hole_poses()[cell.scene.target_hole]
    return T_base_hole.inverse().transform(cell.tool_pose().position)


@pytest.fixture(scope="module")
def admittance_run():
    return run(0, "admittance")


def test_operator_inserts_the_bolt_through_an_admittance_controller(admittance_run):
    op, cell, times, forces, phases, _ = admittance_run
    assert op.done
    assert times[-1] < 10.0
    tip = tip_in_hole(cell)
    assert tip[2] < -0.010  # ≥ 10 mm below the bar's top face
    assert np.linalg.norm(tip[:2]) < 0.001
    assert list(dict.fromkeys(phases)) == ["reach", "align", "descend", "insert", "done"]
    assert np.linalg.norm(forces, axis=1).max() <= op.params.max_force + 1e-9


def test_operator_inserts_the_bolt_through_a_stiffness_controlled_robot():
    op, cell, _, forces, _, _ = run(1, "stiffness")
    assert op.done
    assert tip_in_hole(cell)[2] < -0.010
    assert np.linalg.norm(forces, axis=1).max() <= op.params.max_force + 1e-9


def test_tremor_is_a_spectral_peak_between_8_and_12_hz(admittance_run):
    op, _, times, forces, phases, _ = admittance_run
    inserting = phases == "insert"
    t, f = times[inserting], forces[inserting]
    f = f - np.polynomial.polynomial.polyval(t, np.polynomial.polynomial.polyfit(t, f, 5)).T
    spectrum = np.abs(np.fft.rfft(f * np.hanning(len(t))[:, None], axis=0)).sum(axis=1)
    frequencies = np.fft.rfftfreq(len(t), d=np.mean(np.diff(t)))
    band = (frequencies > 3.0) & (frequencies < 40.0)
    peak = frequencies[band][np.argmax(spectrum[band])]
    assert 8.0 <= peak <= 12.0
    assert peak == pytest.approx(op.tremor_frequency, abs=0.5)


def test_same_seed_same_run_another_seed_another_tremor():
    first = run(3, "admittance", duration=0.6)
    again = run(3, "admittance", duration=0.6)
    other = run(4, "admittance", duration=0.6)
    assert np.array_equal(first[3], again[3])
    assert first[0].tremor_frequency == again[0].tremor_frequency
    assert first[0].tremor_frequency != other[0].tremor_frequency
    assert not np.allclose(
        first[0].tremor(np.linspace(0, 1, 50)), other[0].tremor(np.linspace(0, 1, 50))
    )


def test_operator_pushes_harder_when_the_robot_resists_without_running_ahead():
    op, cell, times, forces, phases, intentions = run(0, "hold", duration=5.0, until_done=False)
    magnitude = np.linalg.norm(forces, axis=1)
    assert magnitude[-1] == pytest.approx(op.params.max_force, rel=0.02)
    assert magnitude.max() <= op.params.max_force + 1e-9
    assert set(phases) == {"reach"}
    # The intention stopped within the lag distance of the (still) tool.
    late = times > 4.0
    assert np.ptp(intentions[late], axis=0).max() < 1e-4
    assert np.linalg.norm(intentions[-1] - cell.tool_pose().position) < 1.2 * op.params.lag_distance


def test_native_teach_mode_needs_more_than_50_newtons():
    op, _, _, forces, phases, _ = run(0, "backdrive", duration=4.0, until_done=False)
    reaching = phases == "reach"
    assert np.linalg.norm(forces[reaching], axis=1).max() > 50.0
    assert np.linalg.norm(forces, axis=1).max() <= op.params.max_force + 1e-9


def test_operator_rejects_bad_input():
    cell = SimCell.from_seed(0)
    hole = cell.scene.hole_poses()[0]
    with pytest.raises(InvalidInputError):
        SimulatedTeacher(cell, cell.tool_pose(), hole, rng=0)
    with pytest.raises(InvalidInputError):
        TeacherParams(max_force=-1.0)
    with pytest.raises(InvalidInputError):
        TeacherParams(delay=(0.2, 0.1))
