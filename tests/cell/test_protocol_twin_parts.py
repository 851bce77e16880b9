"""The protocol twin's parts, each against the real driver it serves: the Mxt controller
(feedback, I/O hand, END, the controller's time running on), the RDT stream (counts, bias) and
the pedal's input events (the socket pedal's presses, debounced)."""

import threading

import numpy as np
import pytest
from hardware_fakes import wait_for

from hrca.cell.twin.mxt_controller import MxtTwinController
from hrca.cell.twin.pedal_server import PedalEventServer
from hrca.cell.twin.rdt_sensor import RDTTwinSensor
from hrca.cell.twin.twin_hand import TwinHand
from hrca.geometry import Pose
from hrca.hardware.input_events import (
    EV_KEY,
    InputEvent,
    SocketEvents,
    decode_event,
    encode_event,
    key_event,
)
from hrca.hardware.melfa import MelfaRobot
from hrca.hardware.melfa_hand import HandSignals, MelfaGripper
from hrca.hardware.netft import NetFTSensor
from hrca.hardware.pedal import EvdevPedal
from hrca.randomness import Stream, stream
from hrca.sim.cell import SimCell
from hrca.sim.ft_sensor import ForceTorqueModel, SimForceTorqueSensor
from hrca.sim.robot import SimRobot

LIMITS = np.array([[-4.0, 4.0]] * 6)


@pytest.fixture
def twin():
    """A twin cell, its arm behind a MxtTwinController with the hand on its I/O."""
    cell = SimCell.from_seed(0)
    lock = threading.Lock()
    robot = SimRobot(cell)
    controller = MxtTwinController(robot, TwinHand(cell, HandSignals()), lock)
    controller.start()
    yield cell, controller
    controller.stop()


def test_the_driver_moves_the_twin_and_reads_its_pose_back(twin):
    cell, controller = twin
    with MelfaRobot("127.0.0.1", LIMITS, port=controller.port, reply_timeout=0.05) as robot:
        start = robot.state()
        # The MELFA's pose is the twin's (mm and A/B/C converted back by the driver).
        assert start.tool.distance(cell.tool_pose())[0] < 1e-6
        assert np.allclose(start.joints, cell.data.qpos[:6], atol=1e-6)
        target = Pose(start.tool.position + np.array([0.0, 0.02, -0.01]), start.tool.quaternion)
        for i in range(1, 401):
            step = min(1.0, i / 200)
            robot.command(
                Pose(
                    start.tool.position + step * (target.position - start.tool.position),
                    start.tool.quaternion,
                )
            )
        reached = robot.state().tool
    assert np.linalg.norm(reached.position - target.position) < 5e-4
    assert cell.tool_pose().distance(target)[0] < 5e-4
    # END ended the session: the arm holds there.
    held = cell.tool_pose()
    # One control period of physics per command, and per period the PC let pass without one
    # (`SimRobot` runs whole physics steps of 1 ms: a period takes 3.5 to 4 ms of them).
    cycles = controller.commands + controller.idle_cycles
    assert cycles * 0.0035 - 1e-9 <= cell.time <= cycles * 0.0040 + 1e-9
    with controller.lock:
        cell.advance(0.2)
    assert cell.tool_pose().distance(held)[0] < 2e-4


def test_the_hand_opens_and_closes_over_the_mxt_io(twin):
    cell, controller = twin
    assert cell.bolt_held
    with MelfaRobot("127.0.0.1", LIMITS, port=controller.port, reply_timeout=0.05) as robot:
        gripper = MelfaGripper(robot, HandSignals(timeout=2.0))
        with gripper:
            assert gripper.holding  # the check inputs say closed
            gripper.release()
            assert not gripper.holding
            assert not cell.bolt_held  # let go: it falls
            gripper.grip()
            assert gripper.holding  # the hand reports closed ...
            assert not cell.bolt_held  # ... on nothing: the bolt fell out of reach


def test_the_controller_time_runs_on_while_the_pc_waits(twin):
    cell, controller = twin
    with MelfaRobot("127.0.0.1", LIMITS, port=controller.port, reply_timeout=0.05) as robot:
        for _ in range(10):
            robot.hold()
        before = cell.time
        assert wait_for(lambda: cell.time > before + 0.1, timeout=5.0)
        robot.hold()
        assert robot.statistics().controller_timeouts > 0


def test_rdt_streams_the_twin_sensor_in_counts_and_honours_the_bias():
    cell = SimCell.from_seed(0)
    lock = threading.Lock()
    model = ForceTorqueModel.ideal()
    sim_sensor = SimForceTorqueSensor(cell, stream(0, Stream.FT_NOISE), model)
    server = RDTTwinSensor(sim_sensor, lock, 500.0, 1e6, 1e6)
    server.start()
    try:
        sensor = NetFTSensor("127.0.0.1", 1e6, 1e6, 500.0, Pose(), 200.0, 4.0, port=server.port)
        with sensor:
            assert wait_for(lambda: sensor.read().time > 0, timeout=2.0)
            assert wait_for(lambda: server.sent > 20, timeout=2.0)
            read = sensor.read().as_array()
            with lock:
                truth = sim_sensor.read().as_array()
            # The tool's weight, as the twin reads it, to a count.
            assert np.allclose(read, truth, atol=2e-6)
            assert np.linalg.norm(read[:3]) > 5.0
            sensor.bias_sensor()
            sent = server.sent
            assert wait_for(lambda: server.sent > sent + 20, timeout=2.0)
            assert np.allclose(sensor.read().as_array(), 0.0, atol=2e-6)
    finally:
        server.stop()


def test_input_event_records_round_trip():
    events = [*key_event(48, 1, 10.25), *key_event(48, 0, 10.33)]
    assert [(e.type, e.value) for e in events] == [(EV_KEY, 1), (0, 0), (EV_KEY, 0), (0, 0)]
    raw = encode_event(events[0])
    assert len(raw) == 24
    assert decode_event(raw) == InputEvent(10, 250000, EV_KEY, 48, 1)
    assert decode_event(raw).timestamp() == pytest.approx(10.25, abs=1e-6)
    with pytest.raises(Exception, match="24 bytes expected, got 23"):
        decode_event(raw[:-1])


def test_the_socket_pedal_reads_the_served_presses():
    pytest.importorskip("evdev")
    server = PedalEventServer("KEY_B")
    server.start()
    try:
        pedal = EvdevPedal(SocketEvents("127.0.0.1", server.port), "KEY_B", 0.05)
        with pedal:
            assert wait_for(lambda: server.readers == 1)
            assert pedal.poll() is None
            server.press()
            assert pedal.wait(2.0) is not None
            server.press()
            server.press()  # asked for at once: pressed after the first is up again
            assert pedal.wait(2.0) is not None
            assert pedal.wait(2.0) is not None
            assert pedal.wait(0.3) is None
            assert pedal.bounces == 0
    finally:
        server.stop()
