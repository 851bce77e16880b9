"""Shared fixtures: seeded random generators and the standard synthetic demonstration."""

import math

import numpy as np
import pytest
from hardware_fakes import FakeMelfa, FakeNetFT

import hrca.sim  # noqa: F401  (MuJoCo fixes its GL backend at import: choose it before any test does)
from hrca.dmp.synthetic import SyntheticDemonstration, synthetic_demonstration


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


@pytest.fixture(scope="session")
def demo() -> SyntheticDemonstration:
    """The 4 s, 2000-sample 6-DoF demonstration of the acceptance tests."""
    return synthetic_demonstration(np.random.default_rng(7), duration=4.0, n_samples=2000)


@pytest.fixture(scope="session")
def skill(tmp_path_factory):
    """The insertion skill taught once with the KTC by the simulated person in scene 0."""
    from hrca.cell.twin.teaching import demonstrate_and_learn

    return demonstrate_and_learn(tmp_path_factory.mktemp("taught"))


@pytest.fixture
def write_demonstration():
    """write(path, complete=True, rest=0.5): record the standard synthetic motion (2 s, 3.5 ms
    cycle, `rest` [s] still at both ends) into a demonstration file at `path`, closed, or
    left unfinished (at path + ".partial") when not `complete`; returns the file's path."""
    from hrca.geometry import Pose
    from hrca.recording import DemonstrationWriter

    def write(path, complete=True, rest=0.5):
        motion = synthetic_demonstration(np.random.default_rng(3), duration=2.0, n_samples=572)
        steps = round(rest / 0.0035)
        positions = np.concatenate(
            ([motion.positions[0]] * steps, motion.positions, [motion.positions[-1]] * steps)
        )
        quaternions = np.concatenate(
            ([motion.quaternions[0]] * steps, motion.quaternions, [motion.quaternions[-1]] * steps)
        )
        writer = DemonstrationWriter(
            path,
            robot="synthetic",
            controller="ktc",
            gains={"stiffness": np.full(6, 100.0)},
            T_tool_sensor=Pose(),
            sensor_frame="ft",
            T_base_hole=Pose(motion.positions[-1] - [0.0, 0.0, 0.01]),
            overwrite=True,
        )
        for i, (p, q) in enumerate(zip(positions, quaternions, strict=True)):
            pose = Pose(p, q)
            writer.append(i * 0.0035, pose, np.zeros(6), np.zeros(6), np.zeros(6), pose)
        if complete:
            writer.close()
            return path
        writer.abandon()
        return writer.partial_path

    return write


@pytest.fixture
def fake_melfa():
    """A MELFA controller speaking Mxt on loopback, its tool at (400, 0, 400) mm, pointing down."""
    with FakeMelfa(pose=(400.0, 0.0, 400.0, math.pi, 0.0, 0.0)) as fake:
        yield fake


@pytest.fixture
def fake_netft():
    """An ATI Net F/T streaming RDT on loopback at 500 Hz."""
    with FakeNetFT(rate=500.0) as fake:
        yield fake
