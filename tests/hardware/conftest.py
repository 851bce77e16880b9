"""Fixtures of the driver tests: drivers on the loopback fakes (tests/conftest.py)."""

import pytest
from hardware_fakes import melfa_robot


@pytest.fixture
def robot(fake_melfa):
    with melfa_robot(fake_melfa, max_lost=3) as robot:
        yield robot
