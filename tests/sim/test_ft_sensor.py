"""The simulated wrist F/T sensor against its model."""

import numpy as np
import pytest

from hrca.errors import DeviceError, InvalidInputError
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import ForceTorqueModel, SimForceTorqueSensor

G = 9.81


def mean_reading(cell, sensor, seconds):
    """Mean force and torque [base frame for force] over `seconds` of samples."""
    forces, torques = [], []
    for _ in range(int(seconds * sensor.rate)):
        cell.step()
        wrench = sensor.read()
        forces.append(wrench.force)
        torques.append(wrench.torque)
    return np.mean(forces, axis=0), np.mean(torques, axis=0), np.std(forces, axis=0)


@pytest.fixture
def cell():
    return SimCell.from_seed(1)


def test_at_rest_it_reads_the_tool_weight(cell):
    with SimForceTorqueSensor(cell, np.random.default_rng(0), ForceTorqueModel.ideal()) as ft:
        cell.advance(0.3)
        force = cell.sensor_to_base(ft.read().force)
    assert force == pytest.approx([0.0, 0.0, -cell.tool.mass * G], abs=1e-3)


def test_with_noise_the_weight_reads_back_within_the_model(cell):
    model = ForceTorqueModel()
    with SimForceTorqueSensor(cell, np.random.default_rng(1), model) as ft:
        cell.advance(0.3)
        force, _, spread = mean_reading(cell, ft, 0.5)
    weight = cell.tool.mass * G
    # The power-on bias (σ 2 N per axis) is still in; 5σ bounds it.
    assert np.linalg.norm(force) == pytest.approx(weight, abs=5 * model.force_offset * np.sqrt(3))
    assert np.all(spread == pytest.approx(model.force_noise, rel=0.25))


def test_readings_are_quantised_and_sampled_at_the_rate(cell):
    model = ForceTorqueModel(rate=500.0)
    with SimForceTorqueSensor(cell, np.random.default_rng(2), model) as ft:
        times = []
        for _ in range(100):
            cell.step()
            times.append(ft.read().time)
        ft.tare(1)
    steps = np.diff(np.unique(times))
    assert steps == pytest.approx(np.full(steps.size, 1 / 500.0), abs=1e-6)
    raw = ft.tare(1).force
    assert np.allclose(raw / model.force_resolution, np.round(raw / model.force_resolution))


def test_taring_removes_the_bias(cell):
    model = ForceTorqueModel()
    with SimForceTorqueSensor(cell, np.random.default_rng(3), model) as ft:
        cell.advance(0.3)
        bias = ft.tare(200)
        force, torque, _ = mean_reading(cell, ft, 0.3)
    assert np.linalg.norm(bias.force) > 1.0  # weight and offset were there
    assert (
        np.abs(force).max()
        <= 4 * model.force_noise / np.sqrt(200) + 3 * model.force_resolution + 0.02
    )
    assert np.abs(torque).max() <= 0.005


def test_a_known_push_reads_back_within_the_noise_model(cell):
    model = ForceTorqueModel()
    push = np.array([8.0, -5.0, 12.0])
    with SimForceTorqueSensor(cell, np.random.default_rng(4), model) as ft:
        cell.advance(0.3)
        ft.tare(200)
        cell.push(push)
        cell.advance(0.5)
        force, _, _ = mean_reading(cell, ft, 0.2)
    measured = cell.sensor_to_base(force)
    # Mean of 200 samples: noise/√200, drift over 0.7 s, and the tool's weight turning by the
    # arm's deflection under the push (tared away only at the tare pose).
    tolerance = 4 * model.force_noise / np.sqrt(200) + 3 * model.force_drift + 0.05
    assert np.abs(measured - push).max() <= tolerance


def test_saturation_is_flagged(cell):
    model = ForceTorqueModel(force_range=5.0)
    with SimForceTorqueSensor(cell, np.random.default_rng(5), model) as ft:
        cell.advance(0.05)
        wrench = ft.read()
    assert wrench.saturated
    assert np.abs(wrench.force).max() <= 5.0


def test_reading_before_connecting_or_taring_too_much_is_an_error(cell):
    ft = SimForceTorqueSensor(cell, np.random.default_rng(6))
    with pytest.raises(DeviceError, match="not connected"):
        ft.read()
    with pytest.raises(InvalidInputError, match="tare needs 1 to"):
        ft.tare(10_000)


def test_sensor_frame_sits_above_the_tool_centre_point(cell):
    with SimForceTorqueSensor(cell, np.random.default_rng(7)) as ft:
        offset = ft.T_tool_sensor.position
    assert offset[:2] == pytest.approx([0.0, 0.0], abs=1e-9)
    assert offset[2] == pytest.approx(-(cell.tool.flange_to_tcp - cell.tool.sensor_height))
