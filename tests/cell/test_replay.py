"""Safe replay (`hrca.cell.replay`): the refusals before anything moves, a demonstration taught
in the twin replayed in the twin, the lead-in's speed, the stops and the return home."""

import dataclasses
import threading

import numpy as np
import pytest
from hardware_fakes import arm_cell_file

from hrca.assembly.skill import Skill
from hrca.cell.events import CycleSample, EventBus, SafetyStop, SessionEnded, StepChanged
from hrca.cell.operator_stop import StopLatch
from hrca.cell.replay import ReplaySession, ReplaySettings, aligned_error
from hrca.cell.replay_path import (
    ReplayPath,
    ReplayRefusedError,
    demonstration_path,
    resolve_source,
)
from hrca.cell.twin.devices import twin_devices
from hrca.cell.twin.replay import replay_in_twin
from hrca.cell.twin.teaching import teach_in_twin
from hrca.devices import RobotMode, RobotProxy
from hrca.dmp.resampling import resample
from hrca.errors import FileFormatError
from hrca.geometry import Pose, quat_angle
from hrca.sim.cell import SimCell

#: The lags searched for the time alignment of a replayed path with the demonstration [s].
LAGS = np.arange(0.0, 0.06, 0.001)


@pytest.fixture(scope="module")
def demo_file(tmp_path_factory):
    """A demonstration taught in the twin's scene 0 by the simulated person 100."""
    path = tmp_path_factory.mktemp("replay") / "demo.h5"
    run = teach_in_twin(scene_seed=0, person_seed=100, out=path)
    assert run.inserted
    return path


@pytest.fixture(scope="module")
def demo(demo_file):
    return resolve_source(demo_file)


class CountingRobot(RobotProxy):
    """The robot, its commands counted."""

    def __init__(self, robot):
        super().__init__(robot)
        self.commands = 0

    def command(self, T_base_tool):
        self.commands += 1
        return self.robot.command(T_base_tool)


@pytest.fixture(scope="module")
def twin():
    """Scene 0's devices, connected, the robot's commands counted (for what must not move)."""
    cell = SimCell.from_seed(0)
    devices = twin_devices(cell, 0, camera=False)
    with devices:
        cell.advance(0.1)
        yield dataclasses.replace(devices, robot=CountingRobot(devices.robot))


def refused(devices, path, settings=None):
    """The refusal of replaying `path`, checking that nothing was commanded and it was
    published."""
    events = []
    bus = EventBus()
    bus.subscribe(events.append)
    before, pose = devices.robot.commands, devices.robot.state().tool
    with pytest.raises(ReplayRefusedError) as error:
        ReplaySession(devices, path, settings, bus).run(return_home=True)
    assert devices.robot.commands == before
    assert devices.robot.state().tool.distance(pose)[0] < 1e-9
    assert isinstance(events[-1], SessionEnded)
    assert not events[-1].success
    assert "refused" in [e.step for e in events if isinstance(e, StepChanged)]
    return str(error.value)


def shifted(demo, offset, name="the demonstration"):
    path = demonstration_path(demo)
    return dataclasses.replace(path, positions=path.positions + offset, source=name)


def test_a_path_out_of_the_workspace_is_refused(twin, demo):
    # Down by 10 cm: the bolt's end of the path goes below the workspace's floor (20 mm).
    message = refused(twin, shifted(demo, [0.0, 0.0, -0.1]))
    assert "leaves the workspace" in message
    assert "sample" in message
    assert "[150, -600, 20]–[850, 600, 900] mm" in message


def test_a_start_far_from_the_robot_is_refused(twin, demo):
    message = refused(twin, shifted(demo, [0.0, 0.35, 0.0]))
    assert "the robot is 350 mm and 0.0° from the start" in message
    assert "at most 300 mm" in message


def test_a_path_too_fast_at_the_speed_fraction_is_refused(twin, demo):
    path = demonstration_path(demo)
    quick = dataclasses.replace(path, times=path.times / 4.0)  # the person, 4 times as quick
    peak = float(
        np.max(np.linalg.norm(np.diff(path.positions, axis=0), axis=1) / np.diff(path.times))
    )
    assert 0.25 < 4 * peak < 2 * 0.25  # over the 0.25 m/s limit at full speed, not at half
    message = refused(twin, quick)
    assert "speed fraction 1 commands a tool speed of" in message
    assert "limit 0.25 m/s" in message
    session = ReplaySession(twin, quick, ReplaySettings(speed_fraction=0.5))
    session.check(twin.robot.state().tool)  # at half speed it passes


def test_nan_short_and_incomplete_demonstrations_are_refused(twin, demo):
    positions = demo.positions.copy()
    positions[7, 1] = np.nan
    with pytest.raises(
        ReplayRefusedError, match="NaN or infinite positions, the first at sample 7"
    ):
        demonstration_path(dataclasses.replace(demo, positions=positions))
    with pytest.raises(ReplayRefusedError, match="5 samples, at least 10 needed"):
        ReplayPath.checked(demo.times[:5], demo.positions[:5], demo.quaternions[:5], "it")
    incomplete = dataclasses.replace(demo, complete=False)
    with pytest.raises(ReplayRefusedError, match="incomplete"):
        demonstration_path(incomplete)
    assert len(demonstration_path(incomplete, allow_incomplete=True)) == len(demo)
    assert twin.robot.commands == 0


def test_a_file_neither_demonstration_nor_skill_is_refused(tmp_path):
    other = tmp_path / "notes.txt"
    other.write_text("hello")
    with pytest.raises(FileFormatError, match="neither a demonstration"):
        resolve_source(other)


def lagged_error(outcome, demo):
    """The largest distance between the replayed tool and the demonstration's, time-aligned
    by the path time each cycle commanded, less the constant lag that fits best [m], and
    that lag [s]."""
    times = demo.times - demo.times[0]
    errors = [
        np.linalg.norm(
            outcome.measured - resample(times, demo.positions, outcome.path_times - lag), axis=1
        ).max()
        for lag in LAGS
    ]
    best = int(np.argmin(errors))
    return float(errors[best]), float(LAGS[best])


@pytest.mark.parametrize("fraction", [1.0, 0.5])
def test_a_replay_in_the_twin_reproduces_the_demonstration(demo, fraction):
    events = []
    bus = EventBus()
    bus.subscribe(events.append)
    outcome = replay_in_twin(demo, 0, ReplaySettings(speed_fraction=fraction), events=bus)
    assert outcome.completed, outcome.reason
    assert not outcome.stopped, outcome.reason
    error, lag = lagged_error(outcome, demo)
    # The library's alignment, on the path it replayed, agrees with this one on the file's.
    np.testing.assert_allclose(aligned_error(outcome), (error, lag), atol=1e-6)
    # Within 1 mm of the demonstration's measured path, behind it by the position servo's lag.
    assert error < 0.001, (error, lag)
    assert lag < 0.04, (error, lag)
    duration = demo.times[-1] - demo.times[0]
    np.testing.assert_allclose(outcome.duration, duration / fraction, atol=0.02)
    # Same cycle, commanded vs measured: the lag's share at the demonstration's speed.
    assert 0.0005 < outcome.tracking_error < 0.004 * fraction + 0.0005
    assert outcome.peak_speed < 0.13 * fraction
    assert outcome.peak_force < 20.0  # into the same hole: contact stays light
    steps = [e.step for e in events if isinstance(e, StepChanged)]
    assert steps == ["check", "replay", "done"]
    cycles = [e for e in events if isinstance(e, CycleSample)]
    assert len(cycles) == len(outcome.times)


def test_in_stiffness_mode_the_replay_gives_way_and_ends_stiff(demo):
    stiffness = (600.0, 600.0, 800.0, 20.0, 20.0, 20.0)  # the assembly task's insertion
    modes = []

    def watch(cell, session):
        modes.append(session.devices.robot)

    outcome = replay_in_twin(demo, 0, ReplaySettings(stiffness=stiffness), scenario=watch)
    assert outcome.completed, outcome.reason
    assert outcome.peak_force < 20.0
    # A spring, not a servo: it follows the path more loosely, still within a centimetre.
    assert 0.002 < aligned_error(outcome)[0] < 0.01
    assert modes[0].mode is RobotMode.POSITION  # holding stiffly again at the end


def test_the_ease_in_stays_slow_and_the_return_home_comes_back(demo):
    start = demo.tool_pose(0)
    # 12 cm off the start and turned 10°: the lead-in is a real movement.
    turn = Pose([0, 0, 0], [np.cos(np.radians(5)), 0, 0, np.sin(np.radians(5))])
    turned = (turn @ Pose([0, 0, 0], start.quaternion)).quaternion
    away = Pose(start.position + np.array([0.08, -0.06, 0.06]), turned)
    states = []
    bus = EventBus()
    bus.subscribe(lambda e: states.append(e) if isinstance(e, (StepChanged, CycleSample)) else None)
    outcome = replay_in_twin(demo, 0, events=bus, start=away, return_home=True)
    assert outcome.completed, outcome.reason
    assert outcome.ease_peak_speed <= 0.05
    assert outcome.ease_peak_speed > 0.04  # it did move at about its speed
    # The ease-in's speeds, measured from the robot's states.
    phase, lead = None, []
    for e in states:
        if isinstance(e, StepChanged):
            phase = e.step
        elif phase == "ease_in":
            lead.append(e.state)
    times = np.array([s.time for s in lead])
    positions = np.array([s.tool.position for s in lead])
    assert np.max(np.linalg.norm(np.diff(positions, axis=0), axis=1) / np.diff(times)) <= 0.05
    quaternions = np.array([s.tool.quaternion for s in lead])
    assert np.max(quat_angle(quaternions[1:], quaternions[:-1]) / np.diff(times)) <= 0.25
    assert outcome.home_error is not None
    assert outcome.home_error < 0.001
    assert outcome.T_base_tool_start.distance(away)[0] < 0.001


def commands_after(events, time):
    """Commands of the cycles that ended after `time`."""
    return [e for e in events if isinstance(e, CycleSample) and e.time > time]


def test_a_pedal_press_holds_the_robot_and_it_returns_home(demo):
    events, cells = [], []
    bus = EventBus()
    bus.subscribe(events.append)
    pressed = {}

    def press_later(cell, session):
        cells.append(cell)
        pressed["time"] = cell.time + 1.5  # near the path's peak speed (115 mm/s)
        session.devices.pedal.press_at(pressed["time"])

    outcome = replay_in_twin(demo, 0, events=bus, scenario=press_later, return_home=True)
    assert outcome.stopped
    assert "the pedal was pressed" in outcome.reason
    stop = next(e for e in events if isinstance(e, SafetyStop))
    # The cycle under way when the foot came down ends; no command follows before the hold.
    during = [e for e in commands_after(events, pressed["time"]) if e.time <= stop.time]
    assert len(during) <= 1
    assert outcome.times[-1] <= pressed["time"] + 0.005
    assert outcome.home_error is not None
    assert outcome.home_error < 0.001
    steps = [e.step for e in events if isinstance(e, StepChanged)]
    assert steps[-2:] == ["return_home", "stopped"]


@pytest.mark.parametrize("kind", ["latch", "event"])
def test_an_external_stop_holds_the_robot_at_once(demo, kind):
    stop = StopLatch() if kind == "latch" else threading.Event()
    events, at = [], {}
    bus = EventBus()

    def watch(event):
        events.append(event)
        if isinstance(event, CycleSample) and event.time > 1.6 and not at:
            at["time"] = event.time
            stop.latch("the panel's button") if kind == "latch" else stop.set()

    bus.subscribe(watch)
    cells = []
    outcome = replay_in_twin(
        demo, 0, events=bus, stop=stop, scenario=lambda cell, session: cells.append(cell)
    )
    assert outcome.stopped
    assert outcome.reason.startswith("STOP:")
    assert commands_after(events, at["time"]) == []  # not one more command
    # It holds: stopped from about 0.1 m/s, it overshoots the held pose by under a mm and
    # settles back on it.
    cell, held = cells[0], outcome.measured[-1]
    assert np.linalg.norm(outcome.measured[-1] - outcome.measured[-2]) / 0.004 > 0.08
    travel = []
    for _ in range(100):
        cell.advance(0.004)
        travel.append(np.linalg.norm(cell.tool_pose().position - held))
    assert max(travel) < 0.001
    assert travel[-1] < 1e-5


def test_a_skill_replays_into_the_scenes_hole(demo_file, demo):
    skill = Skill.from_demonstration(demo)
    outcome = replay_in_twin(skill, 0)
    assert outcome.completed, outcome.reason
    cell = SimCell.from_seed(0)
    goal = skill.goal(cell.scene.hole_poses()[cell.scene.target_hole])
    assert np.linalg.norm(outcome.measured[-1] - goal.position) < 0.001
    assert outcome.peak_force < 40.0


def fake_cell_file(tmp_path, fake_melfa, fake_netft):
    """A cell file of the wire-protocol fakes: robot and F/T sensor, no pedal."""
    return arm_cell_file(
        tmp_path / "cell.toml", fake_melfa.port, fake_netft.port, "[safety]\nmax_age = 0.1\n"
    )


def opening(demo, offset, seconds=1.2):
    """The first `seconds` of `demo`, moved by `offset` [m]."""
    n = int(np.searchsorted(demo.times, demo.times[0] + seconds))
    return dataclasses.replace(
        demo,
        times=demo.times[:n],
        positions=demo.positions[:n] + offset,
        quaternions=demo.quaternions[:n],
    )


def test_a_replay_on_the_real_cell_drives_the_fake_controller(
    tmp_path, demo, fake_melfa, fake_netft
):
    from hrca.cell.config import load_cell_config
    from hrca.cell.replay import replay_on_cell

    config = load_cell_config(fake_cell_file(tmp_path, fake_melfa, fake_netft))
    # The twin's demonstration, moved to start where the fake's tool is (400, 0, 400) mm.
    start = fake_melfa.position_m()
    moved = opening(demo, start - demo.positions[0])
    outcome = replay_on_cell(config, moved, return_home=True)
    assert outcome.completed, outcome.reason
    commanded = 1e-3 * np.array([r["pose"][:3] for r in fake_melfa.received if r["command"] == 1])
    path = moved.positions
    assert np.linalg.norm(commanded - path[-1], axis=1).min() < 1e-4  # it got to the path's end
    np.testing.assert_allclose(fake_melfa.position_m(), start, atol=1e-4)  # and came back
    assert fake_melfa.errors == []


def test_a_refused_replay_sends_the_real_robot_nothing(tmp_path, demo, fake_melfa, fake_netft):
    from hrca.cell.config import load_cell_config
    from hrca.cell.replay import replay_on_cell

    config = load_cell_config(fake_cell_file(tmp_path, fake_melfa, fake_netft))
    far = opening(demo, fake_melfa.position_m() - demo.positions[0] + [0.0, 0.4, 0.0])
    with pytest.raises(ReplayRefusedError, match="the robot is 400 mm"):
        replay_on_cell(config, far)
    assert [r for r in fake_melfa.received if r["command"] == 1] == []
