"""The operator station on the twin, without a browser: teach, learn and assemble through the
virtual pedal; STOP mid-insertion holds the robot and latches; stale and double presses are
refused; a front end lost mid-run stops the robot."""

import time

import numpy as np
import pytest
import rerun as rr

from hrca.cell import rerun_layout as layout
from hrca.cell.events import CycleSample, SafetyStop
from hrca.cell.operator_stop import LatchedRobot, OperatorStopError, StopLatch
from hrca.cell.station import DISCONNECTED, Station
from hrca.cell.twin.station_cell import TwinStationCell
from hrca.geometry import Pose
from hrca.vision.pipeline import make_detector


def wait_for(station, predicate, what, timeout=180.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        view = station.view()
        if predicate(view):
            return view
        time.sleep(0.02)
    view = station.view()
    pytest.fail(f"timed out waiting for {what}: step {view.step}, {view.messages[-3:]}")


class Commands:
    """Every cycle the sessions report, with the wall time it was heard."""

    def __init__(self):
        self.cycles = []

    def __call__(self, event):
        if isinstance(event, CycleSample):
            self.cycles.append((time.monotonic(), event))


@pytest.fixture(scope="module")
def station(tmp_path_factory):
    heard = Commands()
    station = Station(
        lambda: TwinStationCell(seed=1, rate=100.0),
        tmp_path_factory.mktemp("cell"),
        make_detector("classical"),
        subscribers=[heard],
        record=True,
    )
    station.heard = heard
    station.client_connected()
    wait_for(station, lambda v: v.job is None, "the twin to start")
    yield station
    station.close()


def test_teach_learn_and_assemble_through_the_virtual_pedal(station):
    assert station.assemble() == "choose or learn a skill first"
    assert station.end_demonstration() == "no demonstration is being recorded"
    assert station.view().image.shape == (480, 640, 3)  # the camera's view of the bar placed
    assert station.teach() is None
    assert station.teach().startswith("busy")
    view = wait_for(station, lambda v: v.step == "wait_for_start", "the start of teaching")
    assert station.press_pedal(view.step_number - 1).startswith("the step has changed")
    assert station.press_pedal(view.step_number) is None
    assert station.press_pedal(view.step_number) == "the pedal was pressed already for this step"
    view = wait_for(station, lambda v: v.job is None, "the end of teaching")
    assert view.step == "done", view.messages
    assert view.takes == ("episode_0000.h5",)
    assert station.learn() is None
    view = wait_for(station, lambda v: v.job is None and v.skill, "learning")
    assert view.skill == "episode_0000.json"
    assert view.skills == ("episode_0000.json",)

    station.choose_target(1)
    assert station.assemble(1) is None
    for step in ("wait_for_bar", "hold"):
        view = wait_for(station, lambda v, s=step: v.step == s, step)
        assert view.waits_for_pedal
        assert station.press_pedal(view.step_number) is None
    view = wait_for(station, lambda v: v.job is None, "the end of the assembly")
    (row,) = view.results
    assert row.success, row.message
    assert row.hole == 1
    assert row.localization_error_mm < 1.0
    assert (station.folder / row.folder / "run.json").is_file()
    # The rerun records of both sessions, read back with rerun's reader.
    for record in (
        station.folder / "demos" / "episode_0000.rrd",
        station.folder / row.folder / "run.rrd",
    ):
        entities = {c.entity_path for c in rr.chunk.RrdReader(record).store().stream()}
        assert {f"/{layout.FORCE}", f"/{layout.ROBOT}/link3", f"/{layout.TRUTH}/bar"} <= entities
    assert f"/{layout.PLAN}" in entities
    # What the panel draws: the holes found on the frame (numbered, the target marked), the
    # plan, the path, the arm's joints, the wrench, the truth.
    # (the last frame is the look after the insertion: the bolt hides the target)
    assert len(view.marks) >= 2
    assert {m.index for m in view.marks} <= {0, 1, 2}
    assert view.target == 1
    assert all(0 <= m.u < 640 and 0 <= m.v < 480 for m in view.marks)
    assert view.plan.shape[1] == 3
    assert view.path.shape[0] > 10
    assert view.links.shape == (7, 3)
    assert view.history.shape[1] == 6
    assert np.nanmax(view.history[:, 4]) > 1.0  # contact forces were seen
    assert len(view.truth.holes) == 3
    sources = {source for _, source in view.pedal_presses}
    assert sources == {"panel", "pedal"}  # the simulated teacher's own press at the end


def test_stop_mid_insertion_holds_the_robot_and_latches(station):
    if not station.view().skill:
        pytest.skip("needs the skill of the previous test")
    assert station.assemble(3) is None
    view = wait_for(station, lambda v: v.step == "wait_for_bar", "the bar")
    station.press_pedal(view.step_number)
    wait_for(station, lambda v: v.step == "insert", "the insertion")
    time.sleep(0.05)
    before = len(station.heard.cycles)
    station.stop()
    latched = time.monotonic()
    view = wait_for(station, lambda v: v.job is None, "the run to end")
    assert view.stop == "the operator pressed STOP"
    assert view.step == "failed"
    assert "STOP" in view.failure
    assert len(view.results) == 2  # the other two runs were not started
    assert not view.results[-1].success
    # At most the cycle under way when STOP came was still commanded; nothing after it.
    after = [c for t, c in station.heard.cycles[before:] if t > latched]
    assert len(after) <= 1
    assert station.assemble().startswith("the STOP is latched")
    assert station.teach().startswith("the STOP is latched")
    assert station.reset_stop() is None
    assert station.view().stop is None


def test_a_front_end_lost_mid_run_latches_the_stop(station):
    assert station.teach() is None
    wait_for(station, lambda v: v.step == "wait_for_start", "the start of teaching")
    station.client_disconnected()  # the page reloads: its connection goes first
    assert station.view().stop == DISCONNECTED
    station.client_connected()
    view = wait_for(station, lambda v: v.job is None, "the session to end")
    assert view.stop == DISCONNECTED  # still latched for the page that comes back
    assert station.reset_stop() is None


def test_safety_stops_latch_until_reset(station):
    station._on_event(SafetyStop(0.0, "a force limit"))
    view = station.view()
    assert view.safety_stops[-1][1] == "a force limit"
    assert station.assemble().startswith("a safety stop is latched")
    assert station.reset_safety() is None
    assert station.reset_safety() == "no safety stop is latched"


def test_discard_and_refusals(station):
    takes = station.view().takes
    assert station.select_skill("../../etc/passwd.json").startswith("no skill")
    assert station.assemble(0).startswith("runs must be 1 to")
    assert station.discard_take() is None
    assert station.view().takes == takes[:-1]


class Holding:
    def __init__(self):
        self.held, self.commanded = 0, []

    def hold(self):
        self.held += 1

    def command(self, pose):
        self.commanded.append(pose)


def test_latched_robot_holds_and_refuses_every_command_until_reset():
    robot, stop = Holding(), StopLatch()
    latched = LatchedRobot(robot, stop)
    latched.command(Pose([0.5, 0, 0.3]))
    stop.latch("first")
    stop.latch("second")
    for _ in range(2):
        with pytest.raises(OperatorStopError, match="first"):
            latched.command(Pose([0.5, 0, 0.2]))
    assert robot.held == 2
    assert len(robot.commanded) == 1
    stop.reset()
    latched.command(Pose([0.5, 0, 0.2]))
    assert len(robot.commanded) == 2


def test_a_look_shows_the_holes_and_a_click_chooses_one(station):
    assert station.look() is None
    view = wait_for(station, lambda v: v.job is None, "the look")
    numbered = [m for m in view.marks if m.index is not None]
    assert len(numbered) == 3
    mark = numbered[2]
    assert station.choose_target_at(mark.u + 2.0, mark.v - 1.0) is None
    view = station.view()
    assert view.target == mark.index
    assert [m.index for m in view.marks if m.target] == [mark.index]
    assert station.choose_target_at(mark.u + 300.0, mark.v + 300.0) == "no hole there"
