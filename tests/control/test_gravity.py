"""Estimating the tool's weight from static poses."""

import numpy as np
import pytest

from hrca.control.admittance import tool_weight
from hrca.control.gravity import estimate_tool_load
from hrca.errors import InvalidInputError
from hrca.geometry import quat_exp


def readings(orientations, mass, com, bias, rng, noise=0.0):
    load = np.r_[mass, com]
    identity = np.array([1.0, 0.0, 0.0, 0.0])
    wrenches = np.array([tool_weight(load, q, identity) for q in orientations]) + bias
    return wrenches + rng.normal(0, noise, wrenches.shape)


def test_recovers_mass_centre_of_mass_and_bias(rng):
    orientations = quat_exp(0.5 * rng.normal(0, 1.2, (8, 3)))
    bias = np.array([1.5, -0.7, 2.0, 0.04, -0.02, 0.01])
    com = np.array([0.003, -0.002, 0.07])
    load, found_bias = estimate_tool_load(
        orientations, readings(orientations, 0.93, com, bias, rng)
    )
    assert load.mass == pytest.approx(0.93, abs=1e-9)
    assert load.centre_of_mass == pytest.approx(com, abs=1e-9)
    assert found_bias == pytest.approx(bias, abs=1e-9)


def test_noise_gives_a_close_estimate(rng):
    orientations = quat_exp(0.5 * rng.normal(0, 1.2, (12, 3)))
    com = np.array([0.0, 0.0, 0.06])
    wrenches = readings(orientations, 0.93, com, np.zeros(6), rng, noise=0.05)
    load, _ = estimate_tool_load(orientations, wrenches)
    assert load.mass == pytest.approx(0.93, abs=0.01)
    assert load.centre_of_mass == pytest.approx(com, abs=0.005)


def test_too_few_or_alike_poses_are_refused(rng):
    same = np.tile([1.0, 0.0, 0.0, 0.0], (5, 1))
    with pytest.raises(InvalidInputError, match="too alike"):
        estimate_tool_load(same, np.zeros((5, 6)))
    with pytest.raises(InvalidInputError, match="≥ 3 static poses"):
        estimate_tool_load(same[:2], np.zeros((2, 6)))
