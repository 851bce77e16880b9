"""Fixtures of the driver tests: loopback fakes of the cell's peers and drivers on them."""

import math

import pytest
from hardware_fakes import FakeMelfa, FakeNetFT, melfa_robot


@pytest.fixture
def fake_melfa():
    with FakeMelfa(pose=(400.0, 0.0, 400.0, math.pi, 0.0, 0.0)) as fake:
        yield fake


@pytest.fixture
def robot(fake_melfa):
    with melfa_robot(fake_melfa, max_lost=3) as robot:
        yield robot


@pytest.fixture
def fake_netft():
    with FakeNetFT(rate=500.0) as fake:
        yield fake
