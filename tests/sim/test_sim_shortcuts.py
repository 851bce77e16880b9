"""What the twin does to be cheaper gives what it gave before: the F/T sensor's model applied
in blocks against the model applied sample by sample, the IK's repeated answer, the worker's
bolt axis in scalars, and a camera on a kept OpenGL context."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_rotate
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import HISTORY, ForceTorqueModel, SimForceTorqueSensor
from hrca.sim.worker import _z_axis


class PerSampleModel:
    """The sensor model as it reads in ForceTorqueModel's docstring, one sample at a time:
    the bias drifts by a draw, a draw of noise, the range, then quantisation."""

    def __init__(self, rng: np.random.Generator, m: ForceTorqueModel) -> None:
        self.rng, self.m = rng, m
        self.bias = np.concatenate(
            (rng.normal(0.0, m.force_offset, 3), rng.normal(0.0, m.torque_offset, 3))
        )

    def sample(self, exact: np.ndarray) -> np.ndarray:
        m = self.m
        drift = np.array([m.force_drift] * 3 + [m.torque_drift] * 3)
        self.bias += self.rng.normal(0.0, 1.0, 6) * drift * np.sqrt(1.0 / m.rate)
        noise = np.array([m.force_noise] * 3 + [m.torque_noise] * 3)
        raw = exact + self.bias + self.rng.normal(0.0, 1.0, 6) * noise
        limits = np.array([m.force_range] * 3 + [m.torque_range] * 3)
        raw = np.clip(raw, -limits, limits)
        raw[:3] = np.round(raw[:3] / m.force_resolution) * m.force_resolution
        raw[3:] = np.round(raw[3:] / m.torque_resolution) * m.torque_resolution
        return raw


def test_the_sensor_reads_what_the_model_gives_sample_by_sample():
    cell = SimCell.from_seed(3)
    model = ForceTorqueModel()
    reference = PerSampleModel(np.random.default_rng(5), model)
    sensor = SimForceTorqueSensor(cell, np.random.default_rng(5), model)
    force, torque = cell.model.sensor("ft_force").adr[0], cell.model.sensor("ft_torque").adr[0]

    def exact() -> np.ndarray:
        data = cell.data.sensordata
        return -np.concatenate((data[force : force + 3], data[torque : torque + 3]))

    expected = [reference.sample(exact())]
    cell.push(np.array([3.0, -2.0, 5.0]), np.array([0.1, 0.0, -0.05]))
    readings = []
    with sensor:
        for k in range(2500):  # past a block of draws; reading now and then, as a task does
            cell.step()
            expected.append(reference.sample(exact()))
            if k % 7 == 0 or k > 2400:
                readings.append((sensor.read().as_array(), expected[-1]))
        zero = sensor.tare(50)
    # The same operations in the same order: equal to rounding (a picowton).
    got, want = np.array(readings).transpose(1, 0, 2)
    assert_allclose(got, want, rtol=0, atol=1e-12)
    assert_allclose(zero.as_array(), np.mean(expected[-50:], axis=0), rtol=0, atol=1e-12)


def test_tare_keeps_the_last_history_samples():
    cell = SimCell.from_seed(0)
    with SimForceTorqueSensor(cell, np.random.default_rng(0)) as sensor:
        cell.step(HISTORY + 10)
        sensor.tare(HISTORY)
        with pytest.raises(InvalidInputError, match=f"1 to {HISTORY} samples"):
            sensor.tare(HISTORY + 1)


def test_a_repeated_ik_solve_gives_the_same_joints_and_a_new_target_is_solved_anew():
    cell = SimCell.from_seed(0)
    ik = cell.ik
    start = cell.data.qpos[:6].copy()
    target = cell.tool_pose() @ Pose([0.01, 0.0, 0.02])
    first = ik.solve(target, start)
    again = ik.solve(target, start)
    assert again is not first
    assert_allclose(again, first, rtol=0, atol=0)  # the stored answer to the same question
    moved = cell.tool_pose() @ Pose([-0.02, 0.01, 0.0])
    reached = ik.forward(ik.solve(moved, first))
    assert reached.distance(moved)[0] < 1e-5


def test_the_workers_bolt_axis_is_quat_rotate_of_z():
    rng = np.random.default_rng(1)
    for q in rng.normal(size=(200, 4)):
        q /= np.linalg.norm(q)
        assert_allclose(_z_axis(q), quat_rotate(q, [0.0, 0.0, 1.0]), rtol=0, atol=1e-15)


def test_a_camera_on_a_kept_gl_context_renders_the_same_frame():
    cell = SimCell.from_seed(2)
    with SimRGBDCamera(cell, np.random.default_rng(0)) as camera:
        first = camera.capture()
        gl = camera._gl
    # Closed: its context is kept, and the next camera of this thread takes it.
    with SimRGBDCamera(cell, np.random.default_rng(0)) as camera:
        assert camera._gl is gl
        second = camera.capture()
    assert np.array_equal(first.color, second.color)  # the same rendering of the same state
    assert np.array_equal(first.depth, second.depth)
    assert np.array_equal(first.extras["segmentation"], second.extras["segmentation"])
