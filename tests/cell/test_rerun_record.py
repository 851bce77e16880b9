"""The rerun record of a session, read back with rerun's own reader: a hand-made event
sequence (cheap), a short teaching in the twin, an assembly in the twin through the API and
through `hrca assemble --rerun`."""

import collections
import logging
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from hrca.cell import rerun_layout as layout
from hrca.cell.events import (
    CycleSample,
    EventBus,
    FrameCaptured,
    Message,
    PathPlanned,
    SafetyStop,
    SessionEnded,
    StepChanged,
)
from hrca.cell.rerun_bodies import ModelBodies, arm_bodies, site_in_site
from hrca.cell.rerun_record import FORCE_SCALE, RerunRecorder
from hrca.devices import CameraIntrinsics, RGBDFrame, RobotState, Wrench
from hrca.errors import HrcaError
from hrca.geometry import Pose
from hrca.sim.arm import READY
from hrca.sim.cell import SimCell
from hrca.vision.detections import HoleDetections, HoleEstimate
from hrca.vision.pipeline import ClassicalHoleDetector

rr = pytest.importorskip("rerun")

ARM = ("base", "link1", "link2", "link3", "link4", "link5", "link6", "ft_sensor", "gripper")
DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # tool z pointing down


def read(path):
    """{entity path: [chunks]} of the file's recording, read with rerun's reader."""
    chunks = collections.defaultdict(list)
    for chunk in rr.chunk.RrdReader(path).store().stream():
        chunks[chunk.entity_path].append(chunk)
    return chunks


def rows(chunks, static=False):
    return sum(c.num_rows for c in chunks if c.is_static == static)


def values(chunks, component):
    """Every row's value of `component` (e.g. "Points3D:positions"), in file order."""
    found = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        if component in batch.schema.names:
            found += batch.column(component).to_pylist()
    return found


def texts(record):
    """The text log's lines, in file order."""
    return [line for row in values(record["/" + layout.LOG], "TextLog:text") for line in row]


def hole(index, x, confidence=0.9):
    T = Pose([x, 0.0, 0.12], DOWN)
    return HoleEstimate(
        Pose([x - 0.5, 0.0, 0.4]), T, 0.0043, 1e-4, 40, 1e-6, 200, confidence, 90, index=index
    )


def frame(time):
    k = CameraIntrinsics(64, 48, 60.0, 60.0, 32.0, 24.0)
    depth = np.full((48, 64), 0.4, dtype=np.float32)
    depth[:5] = 0.0  # invalid
    color = np.zeros((48, 64, 3), dtype=np.uint8)
    return RGBDFrame(color, depth, k, time, T_base_camera=Pose([0.5, 0.0, 0.5], [0, 1.0, 0, 0]))


def cycle(time, wrench):
    tool = Pose([0.45, 0.0, 0.3 - 0.1 * time], DOWN)
    state = RobotState(time, tool, READY, np.zeros(6))
    return CycleSample(time, state, tool, wrench)


def hand_made_session():
    """100 cycles of 4 ms (a wrench on 80 of them, one NaN), a frame with two holes, a plan,
    a step, a message, a stop, the end."""
    events = [StepChanged(0.0, "assembly", "insert", "Keep clear.")]
    for k in range(100):
        t = 0.004 * (k + 1)
        wrench = None if k % 5 == 4 else Wrench(t, np.array([0.0, 0.0, -2.0]), np.zeros(3))
        if k == 10:
            wrench = Wrench(t, np.array([np.nan, 0.0, 0.0]), np.zeros(3))
        events.append(cycle(t, wrench))
        if k == 20:
            found = HoleDetections((hole(0, 0.44), hole(1, 0.50)), numbered=True)
            events.append(FrameCaptured(t, frame(t), found, target=1))
            events.append(
                PathPlanned(
                    t, np.linspace([0.45, 0, 0.3], [0.5, 0, 0.12], 30), found.holes[1].T_base_hole
                )
            )
    events += [
        Message(0.4, "warning", "a line"),
        SafetyStop(0.4, "force over the limit"),
        SessionEnded(0.4, "assembly", False, "stopped"),
    ]
    return events


def test_a_hand_made_session_is_in_the_file(tmp_path):
    path = tmp_path / "sub" / "run.rrd"
    bus = EventBus()
    with RerunRecorder(path, "hand-made", flush_every=32) as recorder:
        recorder.attach(bus).attach(bus)  # attached once only
        for event in hand_made_session():
            bus.publish(event)
    record = read(path)
    # Every cycle with a reading in the wrench series (the NaN kept), the speed between cycles.
    assert rows(record["/" + layout.FORCE]) == 80
    assert rows(record["/" + layout.TORQUE]) == rows(record["/" + layout.FORCE_NORM]) == 80
    assert rows(record["/" + layout.SPEED]) == 99
    force = np.array(values(record["/" + layout.FORCE], "Scalars:scalars"))
    assert np.isnan(force[8, 0])  # cycle 10
    assert np.allclose(force[0], [0.0, 0.0, -2.0])
    # The links at 50 Hz from 4 ms to 400 ms and the last cycle: 20 + 1 samples.
    for body in ARM:
        assert rows(record[f"/{layout.ROBOT}/{body}"]) == 21
    assert rows(record[f"/{layout.ROBOT}/link2/capsules"], static=True) == 1
    # Force arrows where the link samples had a finite reading.
    assert rows(record["/" + layout.WRENCH]) == 19  # not k = 10 (NaN) nor 99 (no reading)
    # The tool points down: the sensor's -2 N along its z pushes up in the base frame, at the
    # sensor 0.145 m above the tip.
    (arrow,) = values(record["/" + layout.WRENCH], "Arrows3D:vectors")[0]
    (origin,) = values(record["/" + layout.WRENCH], "Arrows3D:origins")[0]
    assert np.allclose(arrow, [0.0, 0.0, 2.0 * FORCE_SCALE])
    assert np.allclose(origin, [0.45, 0.0, 0.2996 + 0.145])
    holes = values(record["/" + layout.HOLES], "Points3D:positions")
    assert np.allclose(holes[0], [[0.44, 0.0, 0.12], [0.50, 0.0, 0.12]])
    labels = values(record["/" + layout.HOLES], "Points3D:labels")[0]
    assert labels == ["0 (0.90)", "1 target (0.90)"]
    (plan,) = values(record["/" + layout.PLAN], "LineStrips3D:strips")[0]  # one strip
    assert len(plan) == 30
    for entity in (layout.COLOR, layout.DEPTH, layout.IMAGE, layout.CLOUD, layout.CAMERA):
        assert rows(record["/" + entity]) == 1, entity
    cloud = values(record["/" + layout.CLOUD], "Points3D:positions")[0]
    assert np.allclose(np.array(cloud)[:, 2], 0.4)  # the invalid rows left out
    lines = texts(record)
    assert lines[0] == "assembly: insert: Keep clear."
    assert "safety stop: force over the limit" in lines
    assert lines[-1] == "assembly ended (failure): stopped"
    segments = [
        strip for (strip,) in values(record["/" + layout.MEASURED_PATH], "LineStrips3D:strips")
    ]
    assert len(segments) == 21  # one per link sample, each from the one before
    assert np.allclose([a[1] for a in segments[:-1]], [b[0] for b in segments[1:]])
    assert np.allclose(segments[-1][1], [0.45, 0.0, 0.3 - 0.04])
    assert "/" + layout.TRUTH_HOLES not in record  # no twin attached


def test_the_recorder_never_raises_into_the_session(tmp_path, caplog):
    broken = CycleSample(0.1, RobotState(0.1, Pose(), np.zeros(2), np.zeros(2)), Pose(), None)
    with (
        RerunRecorder(tmp_path / "run.rrd", flush_every=1) as recorder,
        caplog.at_level(logging.WARNING),
    ):
        recorder(broken)
        recorder(broken)
    assert sum("was not recorded" in r.getMessage() for r in caplog.records) == 1
    recorder(broken)  # closed: ignored


def test_without_rerun_the_error_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "rerun", None)
    with pytest.raises(HrcaError, match=r"install hrca\[rerun\]"):
        RerunRecorder(tmp_path / "run.rrd")


def test_the_arm_drawn_from_the_joints_is_the_twins_arm():
    cell = SimCell.from_seed(3)
    cell.advance(0.05)
    arm = ModelBodies(cell.model, arm_bodies(cell.model))
    assert arm.names == ARM
    positions, quaternions = arm.poses_from_joints(cell.data.qpos[:6].copy())
    live_p, live_q = arm.poses_in(cell.data)
    assert np.allclose(positions[0], live_p, atol=1e-12)
    assert np.allclose(quaternions[0], live_q, atol=1e-12)
    T_tool_sensor = cell.tool_pose().inverse() @ cell.T_base_sensor()
    assert site_in_site(cell.model, "tcp", "ft").distance(T_tool_sensor)[0] < 1e-12


def test_a_short_teaching_in_the_twin(tmp_path):
    from hrca.cell.twin.teaching import teach_in_twin

    bus, cycles = EventBus(), []
    bus.subscribe(lambda e: cycles.append(e) if isinstance(e, CycleSample) else None)
    with RerunRecorder(tmp_path / "teach.rrd", "teaching") as recorder:
        teach_in_twin(0, 1, max_duration=0.5, events=bus, scenario=recorder.attach_twin)
    record = read(tmp_path / "teach.rrd")
    assert rows(record["/" + layout.FORCE]) == len(cycles) > 100
    assert rows(record[f"/{layout.TRUTH}/bar"]) == rows(record[f"/{layout.ROBOT}/link1"]) > 20
    assert texts(record)[0].startswith("teaching: wait_for_start")


def test_an_assembly_in_the_twin_has_every_cycle_and_the_truth(tmp_path, skill):
    from hrca.cell.twin.assembly import assemble_in_twin

    bus, published = EventBus(), []
    bus.subscribe(published.append)
    with RerunRecorder(tmp_path / "run.rrd") as recorder:
        detector = ClassicalHoleDetector()
        run = assemble_in_twin(skill, 11, detector, 1, events=bus, scenario=recorder.attach_twin)
    assert run.outcome.success
    cycles = [e for e in published if isinstance(e, CycleSample)]
    frames = [e for e in published if isinstance(e, FrameCaptured)]
    record = read(tmp_path / "run.rrd")
    assert rows(record["/" + layout.FORCE]) == sum(c.wrench is not None for c in cycles)
    assert rows(record["/" + layout.SPEED]) == len(cycles) - 1
    found = values(record["/" + layout.HOLES], "Points3D:positions")
    assert [len(f) for f in found] == [len(f.detections.holes) for f in frames]
    assert len(values(record["/" + layout.TRUTH_HOLES], "Points3D:positions")[0]) == 3
    assert rows(record[f"/{layout.TRUTH}/bolt"]) == rows(record[f"/{layout.ROBOT}/gripper"])


def test_hrca_assemble_writes_the_record(tmp_path, skill):
    from hrca.cli import app

    skill.save(tmp_path / "skill.json")
    out, record_path = tmp_path / "run", tmp_path / "run" / "run.rrd"
    arguments = ["assemble", "--skill", str(tmp_path / "skill.json"), "--hole", "1", "--seed", "31"]
    arguments += ["--detector", "classical", "--out", str(out), "--rerun", str(record_path)]
    result = CliRunner().invoke(app, arguments, env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    assert f"Rerun record: {record_path}" in result.output
    record = read(record_path)
    for body in ARM:
        assert rows(record[f"/{layout.ROBOT}/{body}"]) > 100
    for entity in (
        layout.FORCE,
        layout.PLAN,
        layout.HOLES,
        layout.COLOR,
        layout.DEPTH,
        layout.WRENCH,
    ):
        assert rows(record["/" + entity]) >= 1, entity
    first_frame = values(record["/" + layout.HOLES], "Points3D:positions")[0]
    assert len(first_frame) == 3
    assert rows(record[f"/{layout.TRUTH}/bar"]) > 100
    assert rr.chunk.RrdReader(record_path).blueprints()  # opens with the default layout


def test_hrca_demo_writes_one_record_per_session(tmp_path):
    from hrca.cli import app
    from hrca.cli.view import rrd_files

    arguments = ["demo", "--out", str(tmp_path), "--runs", "1", "--detector", "classical"]
    result = CliRunner().invoke(app, [*arguments, "--rerun"], env={"COLUMNS": "300"})
    assert result.exit_code == 0, result.output
    teaching, run = tmp_path / "teaching.rrd", tmp_path / "run_0" / "run.rrd"
    assert rrd_files(tmp_path) == [teaching, run]  # what `hrca view OUT` opens
    assert texts(read(teaching))[0].startswith("teaching: wait_for_start")
    assert texts(read(run))[0].startswith("assembly: wait_for_bar")
    assert rows(read(run)[f"/{layout.TRUTH}/bar"]) > 100


def test_hrca_teach_records_only_a_session(tmp_path):
    from hrca.cli import app

    arguments = ["teach", "--controller", "native", "--out", str(tmp_path / "demo.h5")]
    result = CliRunner().invoke(app, [*arguments, "--rerun", str(tmp_path / "teach.rrd")])
    assert result.exit_code == 1
    assert "only with --controller ktc" in result.output
    assert not (tmp_path / "teach.rrd").exists()
