"""Fixtures of the driver tests: loopback fakes of the cell's peers and drivers on them."""

import math
from pathlib import Path

import pytest
from hardware_fakes import FakeMelfa, FakeNetFT, melfa_robot


def pytest_collection_modifyitems(config, items):
    """Skip this folder's slow tests unless the marker expression asks for them."""
    if "slow" in (config.getoption("markexpr") or ""):
        return
    skip = pytest.mark.skip(reason="slow; run with -m slow")
    here = Path(__file__).parent
    for item in items:
        if "slow" in item.keywords and item.path.is_relative_to(here):
            item.add_marker(skip)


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
