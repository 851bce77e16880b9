"""Shared fixtures: seeded random generators and the standard synthetic demonstration."""

import numpy as np
import pytest

import hrca.sim  # noqa: F401  (picks the headless GL backend before any test imports mujoco)
from hrca.dmp.synthetic import Demonstration, synthetic_demonstration


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def demo() -> Demonstration:
    """The 4 s, 2000-sample 6-DoF demonstration of the acceptance tests."""
    return synthetic_demonstration(np.random.default_rng(7), duration=4.0, n_samples=2000)


@pytest.fixture(scope="session")
def skill(tmp_path_factory):
    """The insertion skill taught once with the KTC by the simulated person in scene 0."""
    from hrca.experiments.generalization import demonstrate_and_learn

    return demonstrate_and_learn(tmp_path_factory.mktemp("taught"))
