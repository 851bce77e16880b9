"""A teaching session between two pedal presses, recorded and published as it happens (here
on the twin's devices)."""

import threading

import numpy as np
import pytest

from hrca.cell.command_monitor import MonitoredRobot
from hrca.cell.devices import build_controller
from hrca.cell.events import (
    CycleSample,
    EventBus,
    Recorded,
    SafetyStop,
    SessionEnded,
    StepChanged,
)
from hrca.cell.teaching import TeachingSession
from hrca.cell.twin.devices import twin_devices
from hrca.errors import HrcaError
from hrca.geometry import Pose
from hrca.recording import DemonstrationWriter, RecordingBackloggedError, read_demonstration
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import ForceTorqueModel, SimForceTorqueSensor


def ideal_twin(seed: int = 0):
    """The twin's devices of scene `seed` with a noise-free sensor."""
    cell = SimCell.from_seed(seed)
    devices = twin_devices(cell, seed, camera=False)
    devices.sensor = SimForceTorqueSensor(cell, np.random.default_rng(0), ForceTorqueModel.ideal())
    return cell, devices


def test_pedal_to_pedal_records_the_push_and_publishes_it(tmp_path):
    cell, devices = ideal_twin()
    events = EventBus()
    seen = []
    events.subscribe(seen.append)
    with devices:
        start = devices.robot.state().tool.position.copy()
        session = TeachingSession(
            devices, build_controller(devices), tmp_path / "demo.h5", "twin", events
        )
        devices.pedal.press_at(cell.time + 0.2)
        devices.pedal.press_at(cell.time + 1.2)
        cell.on_step(
            lambda: cell.push(np.array([0.0, 8.0, 0.0]) if cell.time > 0.3 else np.zeros(3))
        )
        holes = [
            Pose(start + np.array([0.0, 0.5, 0.0])),
            Pose(start + np.array([0.0, 0.03, -0.05])),
        ]
        outcome = session.run(holes)
    demo = read_demonstration(tmp_path / "demo.h5")
    assert demo.complete
    assert [name for _, name in demo.events] == ["pedal", "pedal"]
    assert outcome.duration == pytest.approx(1.0, abs=0.02)
    moved = demo.positions[-1] - start
    assert moved[1] > 0.02  # pushed along +y, it went along +y
    assert abs(moved[0]) < 0.002
    assert demo.hole.distance(holes[1])[0] == 0.0  # the hole nearest the tip at the end
    steps = [e.step for e in seen if isinstance(e, StepChanged)]
    assert steps == ["wait_for_start", "teaching", "done"]
    cycles = [e for e in seen if isinstance(e, CycleSample)]
    assert len(cycles) == len(demo)  # one event per recorded cycle
    np.testing.assert_array_equal(cycles[-1].state.tool.position, demo.positions[-1])  # stored
    assert isinstance(seen[-1], SessionEnded)
    assert seen[-1].success


def test_no_press_means_no_teaching(tmp_path):
    _, devices = ideal_twin()
    events = EventBus()
    seen = []
    events.subscribe(seen.append)
    with devices:
        session = TeachingSession(
            devices, build_controller(devices), tmp_path / "demo.h5", "twin", events, 0.5
        )
        with pytest.raises(HrcaError, match="no pedal press"):
            session.run()
    assert not (tmp_path / "demo.h5").exists()
    assert isinstance(seen[-1], SessionEnded)
    assert not seen[-1].success


def test_a_subscriber_that_fails_does_not_stop_the_session(tmp_path):
    cell, devices = ideal_twin()
    events = EventBus()

    def broken(event):
        raise RuntimeError("a viewer's bug")

    events.subscribe(broken)
    with devices:
        session = TeachingSession(devices, build_controller(devices), None, "twin", events)
        devices.pedal.press()
        devices.pedal.press_at(cell.time + 0.1)
        outcome = session.run()
    assert outcome.cycles > 20


def test_recorded_follows_the_blocks_the_writer_thread_makes_durable(tmp_path):
    cell, devices = ideal_twin()
    events = EventBus()
    recorded = []
    events.subscribe(lambda e: recorded.append(e) if isinstance(e, Recorded) else None)
    with devices:
        session = TeachingSession(
            devices, build_controller(devices), tmp_path / "demo.h5", "twin", events
        )
        devices.pedal.press_at(cell.time + 0.1)
        devices.pedal.press_at(cell.time + 2.1)
        session.run()
    demo = read_demonstration(tmp_path / "demo.h5")
    counts = [e.samples for e in recorded]
    assert counts, "no block was reported on disk"
    assert counts == sorted(set(counts))  # each growth once
    assert all(n % 50 == 0 and n <= len(demo) for n in counts)
    assert {e.path for e in recorded} == {str(tmp_path / "demo.h5.partial")}


def test_a_backlogged_recording_holds_the_robot_and_keeps_what_it_recorded(tmp_path, monkeypatch):
    import hrca.cell.teaching as teaching

    writers, gate = [], threading.Event()

    def backlogging_writer(*args, **kwargs):  # a disk that stalls: no block is written
        writer = DemonstrationWriter(*args, **kwargs, queue_blocks=1, backlog_wait=0.0)
        write = writer._sink._write_buffer

        def stalled(block):
            gate.wait()
            write(block)

        writer._sink._write_buffer = stalled
        writers.append(writer)
        return writer

    monkeypatch.setattr(teaching, "DemonstrationWriter", backlogging_writer)
    cell, devices = ideal_twin()
    events = EventBus()
    seen = []
    events.subscribe(seen.append)
    events.subscribe(lambda e: gate.set() if isinstance(e, SafetyStop) else None)
    with devices:
        devices.robot = MonitoredRobot(devices.robot)
        session = TeachingSession(
            devices, build_controller(devices), tmp_path / "demo.h5", "twin", events
        )
        devices.pedal.press_at(cell.time + 0.1)
        devices.pedal.press_at(cell.time + 5.0)
        with pytest.raises(RecordingBackloggedError, match="not recorded") as raised:
            session.run()
        assert devices.robot.holding
    assert not (tmp_path / "demo.h5").exists()
    demo = read_demonstration(tmp_path / "demo.h5.partial")  # abandoned, every sample kept
    assert demo.complete is False
    assert len(demo) == raised.value.kept == writers[0].n_samples > 0
    assert [name for _, name in demo.events] == ["pedal", "stop:ERROR"]
    assert [e.step for e in seen if isinstance(e, StepChanged)][-1] == "failed"
    assert isinstance(seen[-1], SessionEnded)
    assert not seen[-1].success
    assert "teaching stopped, the robot holds" in seen[-1].message
