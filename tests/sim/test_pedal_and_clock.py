"""The simulated pedal and clock, and the wall clock."""

import pytest

from hrca.errors import InvalidInputError
from hrca.hardware.clock import WallClock
from hrca.sim.cell import SimCell, SimClock
from hrca.sim.pedal import SimStepSignal


@pytest.fixture
def cell():
    return SimCell.from_seed(0)


def test_presses_are_taken_in_order(cell):
    with SimStepSignal(cell) as pedal:
        assert pedal.poll() is None
        pedal.press()
        cell.advance(0.01)
        pedal.press()
        first, second = pedal.poll(), pedal.poll()
        assert first.time < second.time
        assert pedal.poll() is None


def test_wait_runs_the_simulation_until_a_scheduled_press(cell):
    with SimStepSignal(cell) as pedal:
        pedal.press_at(0.25)
        event = pedal.wait(timeout=1.0)
        assert event.time == pytest.approx(0.25)
        assert cell.time == pytest.approx(0.25, abs=2 * cell.timestep)


def test_wait_times_out(cell):
    with SimStepSignal(cell) as pedal:
        assert pedal.wait(timeout=0.1) is None
        assert cell.time == pytest.approx(0.1, abs=2 * cell.timestep)
        with pytest.raises(InvalidInputError, match="timeout"):
            pedal.wait(timeout=0.0)


def test_clocks(cell):
    clock = SimClock(cell)
    start = clock.now()
    clock.sleep(0.05)
    assert clock.now() - start == pytest.approx(0.05)
    wall = WallClock()
    before = wall.now()
    wall.sleep(0.01)
    assert wall.now() - before >= 0.009
