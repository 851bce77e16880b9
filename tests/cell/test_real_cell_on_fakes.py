"""The real-cell code path end to end, against the wire-protocol fakes: the MELFA controller
speaking Mxt (with the hand's I/O), the Net F/T streaming RDT, a RealSense recording of a
twin frame played back, and a pedal's evdev events. The same `hrca.cell.real` functions as
`hrca teach|assemble --backend melfa`, and the same sessions as the twin."""

import numpy as np
import pytest
from hardware_fakes import FakePedal
from realsense_recording import record

from hrca.assembly.task import TaskSettings
from hrca.cell.config import load_cell_config
from hrca.cell.events import (
    CycleSample,
    EventBus,
    FrameCaptured,
    Message,
    PathPlanned,
    SessionEnded,
    StepChanged,
)
from hrca.cell.real import assemble_on_cell, teach_on_cell
from hrca.hardware.pedal import EvdevPedal
from hrca.randomness import Stream, stream
from hrca.recording import read_demonstration
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.vision.pipeline import make_detector

pytest.importorskip("pyrealsense2")
pytest.importorskip("evdev")

SCENE = 1003


def pose_table(name, pose):
    position = ", ".join(repr(float(v)) for v in pose.position)
    quaternion = ", ".join(repr(float(v)) for v in pose.quaternion)
    return f"[{name}]\nposition_m = [{position}]\nquaternion_wxyz = [{quaternion}]\n"


def cell_file(tmp_path, fake_melfa, fake_netft, recording=None, T_base_camera=None) -> str:
    """A cell file for the fakes; the robot program's compliance is the task's stiffness."""
    stiffness = ", ".join(f"{k:g}" for k in TaskSettings().stiffness)
    text = f"""version = 1
[robot]
host = "127.0.0.1"
port = {fake_melfa.port}
controller = "CR800"
max_step_m = 0.001
max_step_rad = 0.01
max_lost = 50
joint_limits_deg = [[-230, 230], [-230, 230], [-230, 230], [-230, 230], [-230, 230], [-230, 230]]
program_stiffness = [{stiffness}]
[force_torque]
kind = "netft"
host = "127.0.0.1"
port = {fake_netft.port}
rate_hz = 500.0
counts_per_force = 1000000.0
counts_per_torque = 1000000.0
force_range_n = 200.0
torque_range_nm = 4.0
[force_torque.T_tool_sensor]
position_m = [0.0, 0.0, -0.145]
[tool]
mass_kg = 0.0
centre_of_mass_m = [0.0, 0.0, 0.0]
[pedal]
device = "/dev/input/by-id/usb-fake-pedal-event-kbd"
[gripper]
open_output = 900
close_output = 901
opened_input = 900
closed_input = 901
[safety]
max_age = 0.1
"""
    if recording is not None:
        text += f'[camera]\nrecording = "{recording}"\n' + pose_table(
            "camera.T_base_camera", T_base_camera
        )
    path = tmp_path / "cell.toml"
    path.write_text(text)
    return path


@pytest.fixture
def pedal(monkeypatch):
    """The pedal of the cell file: its events come from a `FakePedal`."""
    fake = FakePedal()
    monkeypatch.setattr(
        EvdevPedal,
        "open",
        classmethod(
            lambda cls, device, key, debounce, grab, clock: cls(fake, key, debounce, clock)
        ),
    )
    yield fake
    fake.close()


def presses_at(events: EventBus, pedal: FakePedal, steps: set[str]) -> list:
    """Press the pedal whenever a session enters one of `steps`; returns the events seen."""
    seen = []

    def listen(event):
        seen.append(event)
        if isinstance(event, StepChanged) and event.step in steps:
            pedal.press()

    events.subscribe(listen)
    return seen


@pytest.fixture(scope="module")
def twin_frame():
    """One noisy RGB-D frame of the twin's scene SCENE, and the scene's true holes."""
    cell = SimCell.from_seed(SCENE)
    with SimRGBDCamera(cell, stream(SCENE, Stream.CAMERA_NOISE)) as camera:
        frame = camera.capture()
    return frame, cell.scene.hole_poses()


def test_a_whole_assembly_session_runs_on_the_fakes(
    skill, tmp_path, fake_melfa, fake_netft, pedal, twin_frame
):
    frame, holes = twin_frame
    k = frame.intrinsics
    depth = np.rint(frame.depth / 0.001).astype(np.uint16)  # the recording's depth unit
    stamps = [1000.0 + i * 1000.0 / 30.0 for i in range(3)]
    record(
        tmp_path / "twin.db3", [(frame.color, depth, t) for t in stamps], (k.fx, k.fy, k.cx, k.cy)
    )
    path = cell_file(tmp_path, fake_melfa, fake_netft, "twin.db3", frame.T_base_camera)
    events = EventBus()
    seen = presses_at(events, pedal, {"wait_for_bar", "hold"})
    fake_melfa.io_delay = 0.05
    outcome = assemble_on_cell(
        load_cell_config(path), skill, make_detector("classical"), hole=1, events=events
    )
    assert outcome.success, outcome.message
    steps = [e.step for e in seen if isinstance(e, StepChanged)]
    assert steps == ["wait_for_bar", "localize", "insert", "hold", "release", "done"]
    assert pedal.presses == 2
    frames = [e for e in seen if isinstance(e, FrameCaptured)]
    assert [f.target for f in frames] == [1, 1]  # localised, then checked after the insertion
    (plan,) = [e for e in seen if isinstance(e, PathPlanned)]  # announced before it moves
    assert plan.T_base_hole.distance(outcome.T_base_hole)[0] < 1e-9
    assert np.linalg.norm(plan.positions[-1] - skill.goal(plan.T_base_hole).position) < 1e-3
    assert outcome.verified
    # The hole was found from the played-back frame, in the base frame, where the twin has it.
    assert outcome.T_base_hole.distance(holes[1])[0] < 1e-3
    # The fake controller was driven down the hole's axis to the skill's depth ...
    commanded = np.array([r["pose"][:3] for r in fake_melfa.received if r["command"] == 1])
    deepest = 1e-3 * commanded[np.argmin(commanded[:, 2])]
    local = holes[1].inverse().transform(deepest)
    assert np.hypot(local[0], local[1]) < 1.5e-3
    assert local[2] < -0.010
    # ... the hand opened over the Mxt I/O fields, and the tool withdrew along the axis.
    assert fake_melfa.outputs.get(900) is True
    assert fake_melfa.outputs.get(901) is False
    assert holes[1].inverse().transform(fake_melfa.position_m())[2] > 0.04
    cycles = [e for e in seen if isinstance(e, CycleSample)]
    assert len(cycles) > 1000
    assert isinstance(seen[-1], SessionEnded)
    assert seen[-1].success


def test_a_teaching_session_records_a_push_on_the_fakes(tmp_path, fake_melfa, fake_netft, pedal):
    path = cell_file(tmp_path, fake_melfa, fake_netft)
    events = EventBus()
    seen = []

    def push_then_stop(event):
        seen.append(event)
        if isinstance(event, StepChanged) and event.step == "teaching":
            fake_netft.wrench = np.array([0.0, 6.0, 0.0, 0.0, 0.0, 0.0])  # a hand pushes +y
        cycles = sum(isinstance(e, CycleSample) for e in seen)
        if isinstance(event, CycleSample) and cycles == 60:
            fake_melfa.inject("drop", 3)  # three replies lost: the state repeats
        if isinstance(event, CycleSample) and cycles == 150:
            pedal.press()

    events.subscribe(push_then_stop)
    config = load_cell_config(path)
    pedal.press()  # hands off: start
    outcome = teach_on_cell(config, tmp_path / "demo.h5", events=events)
    demo = read_demonstration(tmp_path / "demo.h5")
    assert demo.complete
    assert [name for _, name in demo.events] == ["pedal", "pedal"]
    assert outcome.stop.name == "NONE"
    moved = demo.positions[-1] - demo.positions[0]
    # The KTC followed the push over the real drivers: the tool points down (A = π), so the
    # sensor's +y is the base's −y.
    assert moved[1] < -0.005
    assert abs(moved[0]) < 0.002
    assert demo.metadata["control_frame"] == "base"
    # The calibration it ran with is in the file: the cell file's tool (no calibration kept).
    assert demo.calibration["tool_used"]["source"] == "cell file"
    assert demo.calibration["tool_used"]["mass_kg"] == config.tool.mass
    assert demo.calibration["camera"] is None
    steps = [e.step for e in seen if isinstance(e, StepChanged)]
    assert steps == ["wait_for_start", "teaching", "done"]
    # The cycles without a new state are reported and left out of the file, not a crash.
    warnings = [e.text for e in seen if isinstance(e, Message) and e.level == "warning"]
    assert any("no new robot state" in text for text in warnings)
    assert len(demo) < sum(isinstance(e, CycleSample) for e in seen)


def test_the_operator_station_drives_the_real_cell_and_its_stop_holds_the_driver(
    skill, tmp_path, fake_melfa, fake_netft, pedal, twin_frame
):
    """The panel's station on `--backend melfa`: the virtual pedal and the real one both
    step the task; STOP mid-insertion holds the robot through the driver."""
    import time

    from hrca.cell.real_station import RealStationCell
    from hrca.cell.station import Station

    frame, _ = twin_frame
    k = frame.intrinsics
    depth = np.rint(frame.depth / 0.001).astype(np.uint16)
    stamps = [1000.0 + i * 1000.0 / 30.0 for i in range(8)]
    record(
        tmp_path / "twin.db3", [(frame.color, depth, t) for t in stamps], (k.fx, k.fy, k.cx, k.cy)
    )
    path = cell_file(tmp_path, fake_melfa, fake_netft, "twin.db3", frame.T_base_camera)
    fake_melfa.io_delay = 0.05
    folder = tmp_path / "station"
    station = Station(
        lambda: RealStationCell(load_cell_config(path)), folder, make_detector("classical")
    )

    def wait_for(predicate, what, timeout=120.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            view = station.view()
            if predicate(view):
                return view
            time.sleep(0.01)
        pytest.fail(f"timed out waiting for {what}: {station.view().messages[-3:]}")

    try:
        wait_for(lambda v: v.job is None, "the station")
        skill.save(folder / "skills" / "learned.json")
        assert station.select_skill("learned.json") is None
        station.choose_target(1)
        assert station.assemble() is None
        view = wait_for(lambda v: v.step == "wait_for_bar", "the bar")
        assert station.press_pedal(view.step_number) is None  # the panel's pedal
        wait_for(lambda v: v.step == "hold", "the hold")
        pedal.press()  # the cell's own pedal
        view = wait_for(lambda v: v.job is None, "the end")
        assert view.results[-1].success, view.results[-1].message
        assert {source for _, source in view.pedal_presses} == {"panel", "pedal"}

        assert station.assemble() is None
        view = wait_for(lambda v: v.step == "wait_for_bar", "the bar")
        station.press_pedal(view.step_number)
        wait_for(lambda v: v.step == "insert", "the insertion")
        time.sleep(0.3)
        station.stop()
        sent = len(fake_melfa.received)
        view = wait_for(lambda v: v.job is None, "the end")
        assert "STOP" in view.results[-1].message
        moves = [r["pose"][:3] for r in fake_melfa.received[sent:] if r["command"] == 1]
        assert moves  # the driver's hold: the pose it stands at, commanded
        spread = np.ptp(np.array(moves), axis=0)
        assert np.all(spread < 1.0), spread  # [mm]: it held, nothing moved on
    finally:
        station.close()


def test_a_teaching_session_on_the_fakes_is_recorded_for_rerun(
    tmp_path, fake_melfa, fake_netft, pedal
):
    """The real cell's record: the arm posed from the controller's joints through the twin's
    model, every cycle's wrench, the force arrow turned by the cell file's T_tool_sensor."""
    rerun = pytest.importorskip("rerun")
    from hrca.cell import rerun_layout as layout
    from hrca.cell.rerun_record import FORCE_SCALE, RerunRecorder

    config = load_cell_config(cell_file(tmp_path, fake_melfa, fake_netft))
    events = EventBus()
    seen = []

    def push_then_stop(event):
        seen.append(event)
        if isinstance(event, StepChanged) and event.step == "teaching":
            fake_netft.wrench = np.array([0.0, 6.0, 0.0, 0.0, 0.0, 0.0])
        cycles = sum(isinstance(e, CycleSample) for e in seen)
        if isinstance(event, CycleSample) and cycles == 30:
            fake_melfa.inject("drop", 3)  # three replies lost: the state repeats
        if isinstance(event, CycleSample) and cycles == 200:  # 0.7 s: not a double press
            pedal.press()

    events.subscribe(push_then_stop)
    T_tool_sensor = config.device("force_torque").T_tool_sensor
    with RerunRecorder(tmp_path / "teach.rrd", T_tool_sensor=T_tool_sensor) as recorder:
        recorder.attach(events)
        pedal.press()  # hands off: start
        teach_on_cell(config, tmp_path / "demo.h5", events=events)
    chunks = {}
    for chunk in rerun.chunk.RrdReader(tmp_path / "teach.rrd").store().stream():
        chunks.setdefault(chunk.entity_path, []).append(chunk)

    def rows(entity):
        return sum(c.num_rows for c in chunks.get("/" + entity, []) if not c.is_static)

    times = [e.time for e in seen if isinstance(e, CycleSample)]
    assert rows(layout.FORCE) == len(times) >= 200
    assert rows(layout.SPEED) == int(np.sum(np.diff(times) > 0))  # the repeats have none
    assert rows(f"{layout.ROBOT}/link3") > 5
    assert not any(path.startswith("/world/truth") for path in chunks)
    last = chunks["/" + layout.WRENCH][-1].to_record_batch()
    (arrow,) = last.column("Arrows3D:vectors").to_pylist()[-1]
    # The tool points down (A = π): the sensor's +y is the base's −y (the push turns the
    # tool some 8° about x by the time the pedal ends it).
    assert np.linalg.norm(arrow) == pytest.approx(6.0 * FORCE_SCALE, rel=1e-3)
    assert arrow[1] < -0.98 * 6.0 * FORCE_SCALE
