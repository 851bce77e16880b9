"""The steps the cell sees for itself: a hand in the insertion zone from depth, the bar placed
and still, the parts felt by the F/T sensor, the camera's rate, the pedal overriding; on
scripted devices and in the twin with the simulated hand."""

import dataclasses

import numpy as np
import pytest

from hrca.cell.events import CycleSample, StepChanged
from hrca.cell.scene_steps import SceneStepSettings, SceneStepSignal, ZoneWatch, bar_holes
from hrca.devices import (
    CameraIntrinsics,
    Clock,
    ForceTorqueSensor,
    RGBDCamera,
    RGBDFrame,
    RobotState,
    StepEvent,
    StepSignal,
    Wrench,
)
from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose
from hrca.vision.detections import HoleDetections, HoleEstimate

#: A camera 1 m above the table looking straight down (optical z = −z of the base, y = −y).
T_BASE_CAMERA = Pose([0.5, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0])
INTRINSICS = CameraIntrinsics(80, 60, 60.0, 60.0, 39.5, 29.5)
EXACT = SceneStepSettings(pixel_stride=1)


def table(depth: float = 1.0) -> np.ndarray:
    """A depth image of the bare table (z = 0) from the camera."""
    return np.full((INTRINSICS.height, INTRINSICS.width), depth, dtype=np.float32)


def with_patch(depth_image: np.ndarray, x: float, y: float, z: float, half: int = 3):
    """The image with a (2·half)² px patch seen at the point (x, y, z) of the base frame."""
    image = depth_image.copy()
    point = T_BASE_CAMERA.inverse().transform([x, y, z])
    u, v = np.round(INTRINSICS.project(point)).astype(int)
    image[v - half : v + half, u - half : u + half] = point[2]
    return image


class Clockwork(Clock):
    """Time that moves only when told."""

    def __init__(self) -> None:
        self.time = 0.0

    def now(self) -> float:
        return self.time

    def sleep(self, duration: float) -> None:
        self.time += duration


class ScriptedCamera(RGBDCamera):
    """Frames of whatever depth image it holds now, counting the captures."""

    def __init__(self, clock: Clock) -> None:
        self.clock, self.depth, self.captures = clock, table(), 0

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return INTRINSICS

    def connect(self) -> None:
        pass

    def close(self) -> None:
        pass

    def capture(self) -> RGBDFrame:
        self.captures += 1
        return RGBDFrame(
            np.zeros((*self.depth.shape, 3), np.uint8),
            self.depth.copy(),
            INTRINSICS,
            self.clock.now(),
            T_BASE_CAMERA,
        )


class ScriptedSensor(ForceTorqueSensor):
    """Reads the wrench it holds now (sensor frame = tool frame), on top of an offset."""

    def __init__(self) -> None:
        self.offset = np.array([1.0, -2.0, 9.0, 0.05, 0.02, -0.01])  # the tool's weight etc.
        self.wrench = np.zeros(6)

    @property
    def rate(self) -> float:
        return 1000.0

    @property
    def T_tool_sensor(self) -> Pose:
        return Pose()

    def connect(self) -> None:
        pass

    def close(self) -> None:
        pass

    def read(self) -> Wrench:
        values = self.offset + self.wrench
        return Wrench(0.0, values[:3], values[3:])

    def tare(self, n_samples: int = 50) -> Wrench:
        raise AssertionError("the scene signal must not tare the task's sensor")


class Pedal(StepSignal):
    """A pedal pressed by the test."""

    def __init__(self, clock: Clock) -> None:
        self.clock, self.pressed, self.connected = clock, False, False

    def connect(self) -> None:
        self.connected = True

    def close(self) -> None:
        self.connected = False

    def poll(self) -> StepEvent | None:
        if self.pressed:
            self.pressed = False
            return StepEvent(self.clock.now())
        return None

    def wait(self, timeout: float) -> StepEvent | None:
        return self.poll()


def hole(index: int, x: float) -> HoleEstimate:
    pose = Pose([x, 0.0, 0.12])
    return HoleEstimate(pose, pose, 0.00425, 0.0, 100, 0.0, 100, 0.9, 200, index=index)


class ScriptedDetector:
    """Finds the holes it holds now (none: no bar)."""

    def __init__(self) -> None:
        self.xs: list[float] = []

    def __call__(self, frame: RGBDFrame) -> HoleDetections:
        return HoleDetections(tuple(hole(i, x) for i, x in enumerate(self.xs)), (), True)


#: A step comes at most this long after the clear time began [s]: the first frame that saw it
#: comes within one frame interval (50 ms, rounded up to whole 3.5 ms cycles), the one that
#: finds the clear time over within another.
LATEST = 0.5 + 2 * (0.05 + 0.0035) + 1e-9


class Rig:
    """The signal on scripted devices, polled every 3.5 ms control cycle."""

    PERIOD = 0.0035

    def __init__(self, settings: SceneStepSettings | None = None, pedal: bool = False) -> None:
        self.clock = Clockwork()
        self.camera = ScriptedCamera(self.clock)
        self.sensor = ScriptedSensor()
        self.detector = ScriptedDetector()
        self.pedal = Pedal(self.clock) if pedal else None
        self.signal = SceneStepSignal(
            self.camera, self.sensor, self.clock, self.pedal, self.detector, settings
        )

    def enter(self, step: str) -> None:
        self.signal.on_event(StepChanged(self.clock.now(), "assembly", step, ""))

    def run(self, duration: float) -> StepEvent | None:
        """Poll cycle by cycle for up to `duration` [s]; the first event, or None."""
        end = self.clock.now() + duration
        while self.clock.now() < end - 1e-9:
            event = self.signal.poll()
            if event is not None:
                return event
            self.clock.sleep(self.PERIOD)
        return None


def test_points_in_the_watched_zone_count_and_others_do_not():
    watch = ZoneWatch(EXACT)
    frame = ScriptedCamera(Clockwork()).capture()
    assert watch.count(frame) == 0  # the bare table is below the zone
    for (x, y, z), inside in [
        ((0.5, 0.0, 0.2), True),  # above the bar
        ((0.72, 0.0, 0.2), True),  # beside the zone, within the margin
        ((0.5, 0.25, 0.2), True),
        ((0.85, 0.0, 0.2), False),  # beyond the margin
        ((0.5, 0.0, 0.12), False),  # on the bar's top: below the zone
        ((0.5, 0.0, 0.33), False),  # above it
    ]:
        seen = dataclasses.replace(frame, depth=with_patch(frame.depth, x, y, z, half=2))
        assert watch.count(seen) == (16 if inside else 0), (x, y, z)


def test_the_count_is_that_of_the_points_deprojected_one_by_one():
    rng = np.random.default_rng(2)
    frame = ScriptedCamera(Clockwork()).capture()
    depth = rng.uniform(0.6, 1.0, frame.depth.shape).astype(np.float32)
    depth[rng.random(depth.shape) < 0.1] = 0.0  # invalid pixels
    frame = dataclasses.replace(frame, depth=depth)
    settings = SceneStepSettings(pixel_stride=1)
    points = T_BASE_CAMERA.transform(INTRINSICS.deproject_image(depth))
    wider = np.array([settings.margin, settings.margin, 0.0])
    low, high = np.array(settings.zone_low) - wider, np.array(settings.zone_high) + wider
    inside = np.all((points >= low) & (points <= high), axis=-1) & (depth > 0)
    assert 100 < inside.sum() == ZoneWatch(settings).count(frame)


def test_the_robots_tool_is_not_a_hand():
    watch = ZoneWatch(EXACT)
    frame = ScriptedCamera(Clockwork()).capture()
    down = Pose([0.5, 0.0, 0.14], [0.0, 1.0, 0.0, 0.0])  # the tip over the bar, z down
    tool = with_patch(frame.depth, 0.5, 0.0, 0.25)  # the gripper, 11 cm above the tip
    hand = with_patch(frame.depth, 0.7, 0.0, 0.25)  # 20 cm beside it
    assert watch.count(dataclasses.replace(frame, depth=tool), down) == 0
    assert watch.count(dataclasses.replace(frame, depth=tool)) == 36  # where is the tool?
    assert watch.count(dataclasses.replace(frame, depth=hand), down) == 36


def test_a_frame_without_extrinsics_is_refused():
    frame = dataclasses.replace(ScriptedCamera(Clockwork()).capture(), T_base_camera=None)
    with pytest.raises(DeviceError, match="extrinsics"):
        ZoneWatch(EXACT).count(frame)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("frame_period", 0.0),
        ("clear_time", -1.0),
        ("occupied_pixels", 0),
        ("pixel_stride", 1.5),
        ("zone_high", (0.3, 0.17, 0.30)),
        ("tool_envelope", ((0.0, -0.1, 0.02),)),
    ],
)
def test_settings_out_of_range_are_refused(field, value):
    with pytest.raises(InvalidInputError, match=field.split("_")[0]):
        SceneStepSettings(**{field: value})


def test_the_bar_is_there_when_enough_holes_are_found():
    settings = SceneStepSettings()
    found = HoleDetections((hole(0, 0.44), hole(1, 0.5), hole(2, 0.56)), (), True)
    holes = bar_holes(found, settings)
    assert sorted(holes) == [0, 1, 2]
    np.testing.assert_array_equal(holes[1], [0.5, 0.0, 0.12])
    assert bar_holes(HoleDetections(found.holes[:2], (), True), settings) is None
    faint = dataclasses.replace(found.holes[0], confidence=0.1)
    assert bar_holes(HoleDetections((faint, *found.holes[1:]), (), True), settings) is None


def test_the_bar_placed_and_still_with_the_zone_clear_is_a_step_after_the_clear_time():
    rig = Rig()
    rig.enter("wait_for_bar")
    assert rig.run(1.0) is None  # no bar
    rig.detector.xs = [0.44, 0.5, 0.56]
    placed = rig.clock.now()
    event = rig.run(2.0)
    assert event is not None
    assert rig.signal.trigger == "scene"
    assert placed + 0.5 <= event.time <= placed + LATEST
    # at most one frame per 50 ms of the cell clock
    assert rig.camera.captures <= (event.time + 1e-9) // 0.05 + 1


def test_no_step_while_a_hand_is_in_the_zone():
    rig = Rig()
    rig.enter("wait_for_bar")
    rig.detector.xs = [0.44, 0.5, 0.56]
    rig.camera.depth = with_patch(table(), 0.5, 0.0, 0.18, half=8)
    assert rig.run(5.0) is None
    assert rig.signal.occupied
    rig.camera.depth = table()  # the hand leaves
    left = rig.clock.now()
    event = rig.run(2.0)
    assert event is not None
    assert left + 0.5 <= event.time <= left + LATEST


def test_a_brief_absence_from_the_zone_is_no_step():
    rig = Rig()
    rig.enter("wait_for_bar")
    rig.detector.xs = [0.44, 0.5, 0.56]
    hand = with_patch(table(), 0.5, 0.0, 0.18, half=8)
    for _ in range(4):
        rig.camera.depth = hand
        assert rig.run(0.5) is None
        rig.camera.depth = table()
        assert rig.run(0.4) is None  # out for less than the clear time


def test_a_bar_still_moving_is_no_step_yet():
    rig = Rig()
    rig.enter("wait_for_bar")
    for k in range(30):  # slid along by 3 mm every 0.1 s
        rig.detector.xs = [0.44 + 0.003 * k, 0.5 + 0.003 * k, 0.56 + 0.003 * k]
        assert rig.run(0.1) is None
    rig.detector.xs = [0.44 + 0.0031 * 30, 0.5 + 0.003 * 30, 0.56 + 0.003 * 30]
    assert rig.run(0.6) is not None  # still now, within the 2 mm tolerance


def test_a_pedal_press_is_a_step_at_once_even_with_a_hand_in_the_zone():
    rig = Rig(pedal=True)
    rig.enter("wait_for_bar")
    rig.camera.depth = with_patch(table(), 0.5, 0.0, 0.18, half=8)
    assert rig.run(1.0) is None
    rig.pedal.pressed = True
    event = rig.signal.poll()
    assert event == StepEvent(rig.clock.now())
    assert rig.signal.trigger == "pedal"
    rig.signal.connect()
    assert rig.pedal.connected
    rig.signal.close()
    assert not rig.pedal.connected


def test_outside_the_waiting_steps_it_is_only_the_pedal():
    rig = Rig(pedal=True)
    rig.detector.xs = [0.44, 0.5, 0.56]
    assert rig.run(1.0) is None  # no step announced yet
    rig.enter("insert")
    assert rig.run(1.0) is None
    assert rig.camera.captures == 0  # it did not even look
    rig.pedal.pressed = True
    assert rig.signal.poll() is not None
    rig.signal.on_event(StepChanged(0.0, "teaching", "wait_for_start", ""))
    assert rig.run(1.0) is None  # another session's steps are not the assembly's


def test_the_guard_looks_at_the_cameras_rate_or_at_once_when_asked():
    rig = Rig()
    rig.enter("insert")
    assert not rig.signal.hand_in_zone()
    assert rig.camera.captures == 1
    rig.camera.depth = with_patch(table(), 0.5, 0.0, 0.18, half=8)  # a hand reaches in
    rig.clock.sleep(0.02)
    assert not rig.signal.hand_in_zone()  # the last look is not yet a frame period old
    assert rig.camera.captures == 1
    assert rig.signal.hand_in_zone(fresh=True)
    rig.clock.sleep(0.05)
    rig.camera.depth = table()  # and is gone
    assert not rig.signal.hand_in_zone()
    assert rig.camera.captures == 3


def test_the_bolt_let_go_is_not_a_hand():
    """Once the tool has let go (RELEASE) and withdraws, the bolt it left in the bar is
    left out where the tool was; a hand beside it still counts."""
    rig = Rig(SceneStepSettings(pixel_stride=1, occupied_pixels=1))
    at_bar = Pose([0.5, 0.0, 0.12], [0.0, 1.0, 0.0, 0.0])  # the tip in the hole, z down
    up = Pose([0.5, 0.0, 0.20], [0.0, 1.0, 0.0, 0.0])  # withdrawn 8 cm
    bolt = with_patch(table(), 0.5, 0.0, 0.15, half=1)  # its head, 3 cm above the tip
    rig.camera.depth = bolt
    for step, tool, seen in (("hold", at_bar, False), ("release", at_bar, False)):
        held = RobotState(rig.clock.now(), tool, np.zeros(6), np.zeros(6))
        rig.signal.on_event(CycleSample(rig.clock.now(), held, tool))
        rig.enter(step)
        assert rig.signal.hand_in_zone(fresh=True) is seen
    withdrawn = RobotState(rig.clock.now(), up, np.zeros(6), np.zeros(6))
    rig.signal.on_event(CycleSample(rig.clock.now(), withdrawn, up))
    assert not rig.signal.hand_in_zone(fresh=True)
    rig.camera.depth = with_patch(bolt, 0.6, 0.0, 0.2, half=1)
    assert rig.signal.hand_in_zone(fresh=True)
    rig.enter("wait_for_bar")  # a new run: no bolt left there any more
    rig.camera.depth = bolt
    assert rig.signal.hand_in_zone(fresh=True)


def test_hold_needs_the_push_and_the_twist_then_quiet():
    rig = Rig()
    rig.enter("hold")
    assert rig.run(2.0) is None  # nothing felt
    rig.sensor.wrench = np.array([0.0, 0.0, -20.0, 0.0, 0.0, 0.0])  # the second bar
    assert rig.run(1.0) is None
    rig.sensor.wrench = np.zeros(6)
    assert rig.run(1.0) is None  # pushed, but the nut not tightened
    rig.sensor.wrench = np.array([0.0, 0.0, -20.0, 0.0, 0.0, 3.0])  # the nut, about z
    assert rig.run(1.0) is None  # still pressing
    rig.sensor.wrench = np.array([0.3, -0.2, 0.5, 0.02, 0.0, 0.1])  # quiet again
    quiet = rig.clock.now()
    event = rig.run(2.0)
    assert event is not None
    assert quiet + 0.5 <= event.time <= quiet + LATEST


def test_a_twist_across_the_bolt_is_not_the_nut():
    rig = Rig()
    rig.enter("hold")
    rig.run(0.5)
    rig.sensor.wrench = np.array([0.0, 0.0, -20.0, 3.0, 0.0, 0.0])  # about x, not the bolt
    rig.run(1.0)
    rig.sensor.wrench = np.zeros(6)
    assert rig.run(2.0) is None


def test_hold_waits_for_the_hand_to_leave_after_the_parts():
    rig = Rig()
    down = Pose([0.5, 0.0, 0.105], [0.0, 1.0, 0.0, 0.0])  # the bolt in the hole
    rig.signal.on_event(CycleSample(0.0, RobotState(0.0, down, np.zeros(6), np.zeros(6)), down))
    rig.enter("hold")
    tool = with_patch(table(), 0.5, 0.0, 0.2)  # the gripper: left out
    hand = with_patch(tool, 0.62, 0.05, 0.16, half=8)
    rig.camera.depth = hand
    rig.run(0.2)
    rig.sensor.wrench = np.array([0.0, 0.0, 20.0, 0.0, 0.0, -3.0])
    rig.run(1.0)
    rig.sensor.wrench = np.zeros(6)
    assert rig.run(3.0) is None  # quiet, the hand lingering
    rig.camera.depth = tool
    left = rig.clock.now()
    event = rig.run(1.0)
    assert event is not None
    assert left + 0.5 <= event.time <= left + LATEST


def test_wait_lets_the_clock_run_until_the_step():
    rig = Rig()
    rig.enter("wait_for_bar")
    rig.detector.xs = [0.44, 0.5, 0.56]
    event = rig.signal.wait(2.0)
    assert event is not None
    assert 0.5 <= event.time <= LATEST
    rig.enter("wait_for_bar")
    rig.detector.xs = []
    start = rig.clock.now()
    assert rig.signal.wait(1.0) is None
    assert rig.clock.now() == pytest.approx(start + 1.0, abs=1e-9)


# -- in the twin, with the simulated hand ------------------------------------------------------


@pytest.fixture(scope="module")
def twin():
    from hrca.randomness import Stream, stream
    from hrca.sim.camera import SimRGBDCamera
    from hrca.sim.cell import SimCell, SimClock
    from hrca.sim.depth_noise import D435_NOISE
    from hrca.sim.ft_sensor import SimForceTorqueSensor
    from hrca.sim.hand_body import HandGeometry, SimHand
    from hrca.sim.scene import sample_scene

    cell = SimCell(sample_scene(1001), hand=HandGeometry())
    camera = SimRGBDCamera(cell, stream(1001, Stream.CAMERA_NOISE), D435_NOISE, False)
    sensor = SimForceTorqueSensor(cell, stream(1001, Stream.FT_NOISE))
    with camera, sensor:
        yield cell, SimHand(cell), camera, sensor, SimClock(cell)


def test_in_the_twin_the_hand_is_seen_in_the_zone_and_not_outside_it(twin):
    from hrca.sim.hand_body import pointing_pose
    from hrca.sim.worker import HandMotion

    cell, hand, camera, _, _ = twin
    m, settings = HandMotion(), SceneStepSettings()
    watch = ZoneWatch(settings)
    hand.move_to(pointing_pose(m.rest, m.shoulder, m.pitch_deg))
    assert watch.count(camera.capture(), cell.tool_pose()) < 5  # the depth noise's few
    for lift in (0.03, 0.10):  # placing the bar, and over it
        palm = cell.scene.T_base_bar.transform(np.add(m.bar_grasp, [0.0, 0.0, lift]))
        hand.move_to(pointing_pose(palm, m.shoulder, m.pitch_deg))
        assert hand.clearance(settings.zone_low, settings.zone_high) < 0.0
        assert watch.count(camera.capture(), cell.tool_pose()) > 1000


def test_in_the_twin_no_step_while_the_hand_lingers_and_one_after_it_left(twin):
    from hrca.sim.hand_body import HandPath, first_clear, pointing_pose
    from hrca.sim.worker import HandMotion

    cell, hand, camera, sensor, clock = twin
    m, settings = HandMotion(), SceneStepSettings()
    start = cell.time
    palm = cell.scene.T_base_bar.transform(np.add(m.bar_grasp, [0.0, 0.0, m.lift]))
    path = HandPath(pointing_pose(palm, m.shoulder, m.pitch_deg), start)
    path.stay(1.5)  # over the bar, still, the bar placed and still
    path.move(pointing_pose(m.rest, m.shoulder, m.pitch_deg), 0.8)
    hand.follow(path)
    signal = SceneStepSignal(camera, sensor, clock, settings=settings)
    held = RobotState(start, cell.tool_pose(), np.zeros(6), np.zeros(6))
    signal.on_event(CycleSample(start, held, held.tool))
    signal.on_event(StepChanged(start, "assembly", "wait_for_bar", ""))
    event = signal.wait(4.0)
    assert event is not None
    assert signal.trigger == "scene"
    out = first_clear(hand, path, start, settings.zone_low, settings.zone_high)
    assert out > start + 1.5
    # the hand out of the zone (and of its margin) for the clear time, by a frame or so
    assert out + settings.clear_time <= event.time <= out + 1.0
