"""The task's zone guard in the twin: a hand seen in the insertion zone while the robot moves
stops it where it is, holding, with no back off; a guard that never sees one changes
nothing."""

import numpy as np
import pytest

from hrca.assembly.task import HAND_IN_ZONE, AssemblyTask, Step, TaskObserver
from hrca.assembly.zone_guard import ZoneGuard
from hrca.cell.twin.devices import twin_devices
from hrca.sim.cell import SimCell
from hrca.sim.scene import sample_scene
from hrca.sim.worker import SimulatedWorker
from hrca.vision.pipeline import ClassicalHoleDetector


class HandFrom(ZoneGuard):
    """A hand in the zone from `time` of the cell clock on; counts the looks."""

    def __init__(self, cell: SimCell, time: float) -> None:
        self.cell, self.time, self.looks, self.fresh = cell, time, 0, 0

    def hand_in_zone(self, fresh: bool = False) -> bool:
        self.looks += 1
        self.fresh += fresh
        return self.cell.time >= self.time


class Worker(TaskObserver):
    """The simulated worker on the pedal, told the steps; notes the stops and the tool."""

    def __init__(self, worker: SimulatedWorker) -> None:
        self.worker, self.stops, self.tool, self.now = worker, [], [], None
        self.cycles: dict[str, int] = {}

    def step(self, step, prompt):
        self.now = step.value
        self.worker.on_step(step.value)

    def cycle(self, state, command, wrench):
        self.tool.append((state.time, state.tool.position))
        self.cycles[self.now] = self.cycles.get(self.now, 0) + 1

    def stopped(self, reason):
        self.stops.append(reason)


def run_with_guard(skill, hand_at: float):
    cell = SimCell(sample_scene(13))
    devices = twin_devices(cell, 13)
    with devices:
        observer = Worker(SimulatedWorker(cell, devices.pedal))
        guard = HandFrom(cell, hand_at)
        task = AssemblyTask(
            devices.robot,
            devices.sensor,
            devices.camera,
            devices.pedal,
            ClassicalHoleDetector(),
            skill,
            devices.gripper,
            observer=observer,
            guard=guard,
        )
        return task.run(0), guard, observer, cell


@pytest.fixture(scope="module")
def no_hand(skill):
    return run_with_guard(skill, np.inf)


def test_a_hand_in_the_zone_during_the_insertion_stops_the_robot_where_it_is(skill, no_hand):
    outcome = no_hand[0]
    assert outcome.success, outcome.message
    insert = next(r for r in outcome.log if r.step == "insert")
    middle = 0.5 * (insert.start + insert.end)

    outcome, _, observer, cell = run_with_guard(skill, middle)
    assert outcome.step is Step.FAILED
    assert outcome.message == f"insert: {HAND_IN_ZONE}"
    assert observer.stops == [HAND_IN_ZONE]
    stopped = next(p for t, p in observer.tool if t >= middle)
    # held where it was (no back off: that too would move), 1 s later
    cell.advance_to(cell.time + 1.0)
    np.testing.assert_allclose(cell.tool_pose().position, stopped, atol=0.002)
    assert outcome.times[-1] < insert.end


def test_the_guard_looks_afresh_before_each_movement_and_on_every_cycle_of_it(no_hand):
    outcome, guard, observer, _ = no_hand
    assert outcome.success, outcome.message
    assert outcome.search is None
    assert guard.fresh == 2  # before the insertion and the release
    moving = observer.cycles["insert"] + observer.cycles["release"]
    assert guard.looks - guard.fresh == moving  # not while it waits for the pedal
    assert observer.cycles["wait_for_bar"] > 0
    assert observer.cycles["hold"] > 0
