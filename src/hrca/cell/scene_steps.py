"""Step boundaries the cell sees for itself: a `StepSignal` from the camera and the wrist F/T
sensor, so that the worker needs no pedal (a press still counts, at once).

The signal learns which step the task waits for from the session's events (subscribe
`on_event` to the session's bus: `StepChanged` says the step, `CycleSample` where the tool
is), and gives a `StepEvent` when

- WAIT_FOR_BAR: the bar is in the stationary gripper and still — the hole detector finds at
  least `min_holes` holes, none of them more than `still_tolerance` from where it was when
  this run of frames began — and no hand is in the insertion zone, both for `clear_time`;
- HOLD: the F/T sensor has felt the second bar pushed along the bolt (the axial force more
  than `push_threshold` off its reading at the start of the step) and the nut tightened (the
  torque about the bolt more than `twist_threshold` off), and is quiet again (the force
  within `quiet_force`, the torque within `quiet_torque` of that reading), and no hand is in
  the zone, both for `clear_time`.

A hand in the zone: the depth image's points (from the camera's extrinsics) inside the
insertion zone, a box above the bar in the base frame, and outside the robot's tool (a few
cylinders along the tool's axis, where the tool is now, and the bolt where the tool let go of
it). The scene without a hand has
nothing in the zone but the tool, so every such point is closer to the camera than the
scene without a hand would be there; `occupied_pixels` of them (on the image subsampled by
`pixel_stride`) make the zone occupied. Until the tool's pose is known the tool is not left
out: the zone reads occupied if the tool is in it.

The camera is slower than the control cycle: a frame is captured at most every
`frame_period` of the cell clock, and a step is only given on a cycle that has just looked
at a fresh frame, so what it says about the zone is never older than that cycle. The F/T
sensor is read on every poll. A pedal press (the `pedal` given) is a step at once, hand or
not: the worker's explicit word.

The signal is also the task's zone guard (`hrca.assembly.zone_guard.ZoneGuard`): while the
robot moves it looks at the zone at the same rate, the tool left out where the last control
cycle put it, and a hand there stops the robot (`AssemblyTask`); so a press with a hand in
the zone ends the run holding, before the robot has moved.

All poses in the robot base frame, wrenches in the sensor frame, SI units.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.task import Step
from hrca.assembly.zone_guard import ZoneGuard
from hrca.cell.events import CycleSample, Event, StepChanged
from hrca.devices import (
    CameraIntrinsics,
    Clock,
    ForceTorqueSensor,
    RGBDCamera,
    RGBDFrame,
    StepEvent,
    StepSignal,
)
from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose, quat_conjugate, quat_rotate
from hrca.validation import positive_float
from hrca.vision.detections import HoleDetections
from hrca.vision.pipeline import ClassicalHoleDetector, Detector

#: How often `wait` polls while it lets the cell clock run [s].
WAIT_POLL = 0.005


@dataclass(frozen=True)
class SceneStepSettings:
    """How the scene signal sees the steps (SI units, base frame).

    Parameters
    ----------
    frame_period : float
        Capture a frame at most this often, on the cell clock [s].
    zone_low, zone_high : tuple of float, (3,)
        The insertion zone: a box above the bar where the robot works, its lower and upper
        corner in the base frame [m]. The default spans where the bar may be placed
        (`hrca.sim.scene.PlacementRanges`: the fixture at x 0.46–0.54 m, y ±6 cm, turned
        ±20°, the 0.2 m bar's top at z 0.12 m), from 15 mm above the bar's top (clear of the
        fixture's jaws) to 0.30 m (the tool's tip at its home pose).
    margin : float
        The zone is watched this much wider on each side (in x and y; not above or below
        it): a hand whose fingers are in the zone but hidden behind the robot's tool (the
        camera stands in front of the fixture, the worker behind it) still shows its wrist
        and forearm there [m].
    tool_envelope : tuple of (float, float, float)
        The robot's tool as the camera sees it: cylinders about the tool's z axis, each from
        z0 to z1 along it (tool frame: 0 at the bolt's tip, z out of the tool) with radius
        r, (z0, z1, r) [m]. The default holds the bolt and the fingers, then the gripper
        (from 1 cm below its lower face, which the depth noise spreads), the F/T sensor, the
        flange and the wrist.
    bolt_envelope : tuple of float, (3,)
        The bolt as a cylinder (z0, z1, r) in the tool frame while the tool holds it [m]:
        once the task has let go of it (RELEASE), it stays where the tool left it and is
        left out there too.
    occupied_pixels : int
        This many points in the zone (on the subsampled image) make it occupied.
    pixel_stride : int
        Look at every `pixel_stride`-th pixel of every `pixel_stride`-th row.
    clear_time : float
        How long the conditions of a step must hold together before the step is given [s];
        also the longest absence from the zone that is not yet taken as "done".
    min_holes : int
        The bar is there when at least this many holes are found.
    min_confidence : float
        Holes found with a lower confidence do not count.
    still_tolerance : float
        The bar is still while no hole moves more than this [m].
    push_threshold : float
        The second bar's push: the force along the bolt this much off the step's start [N].
    twist_threshold : float
        The nut's torque: the torque about the bolt this much off the step's start [N·m].
    quiet_force, quiet_torque : float
        Quiet again: the force and the torque back within these of the step's start [N],
        [N·m].
    baseline_readings : int
        F/T readings averaged at the start of HOLD as its reference.
    """

    frame_period: float = 0.05
    zone_low: tuple[float, float, float] = (0.33, -0.17, 0.135)
    zone_high: tuple[float, float, float] = (0.67, 0.17, 0.30)
    margin: float = 0.12
    tool_envelope: tuple[tuple[float, float, float], ...] = (
        (-0.085, 0.01, 0.02),
        (-0.33, -0.075, 0.07),
    )
    bolt_envelope: tuple[float, float, float] = (-0.05, 0.01, 0.012)
    occupied_pixels: int = 25
    pixel_stride: int = 2
    clear_time: float = 0.5
    min_holes: int = 3
    min_confidence: float = 0.2
    still_tolerance: float = 0.002
    push_threshold: float = 8.0
    twist_threshold: float = 1.0
    quiet_force: float = 2.0
    quiet_torque: float = 0.3
    baseline_readings: int = 20

    def __post_init__(self) -> None:
        for name in (
            "frame_period",
            "margin",
            "clear_time",
            "still_tolerance",
            "push_threshold",
            "twist_threshold",
            "quiet_force",
            "quiet_torque",
        ):
            positive_float(f"SceneStepSettings.{name}", getattr(self, name))
        for name in ("occupied_pixels", "pixel_stride", "min_holes", "baseline_readings"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise InvalidInputError(
                    f"SceneStepSettings.{name} must be an integer ≥ 1, got {value!r}"
                )
        low, high = np.asarray(self.zone_low, float), np.asarray(self.zone_high, float)
        if low.shape != (3,) or high.shape != (3,) or not np.all(low < high):
            raise InvalidInputError(
                f"the insertion zone must be two corners (3,) with low < high, got "
                f"{self.zone_low!r} and {self.zone_high!r}"
            )
        for cylinder in (*self.tool_envelope, self.bolt_envelope):
            if len(cylinder) != 3 or not cylinder[0] < cylinder[1] or not cylinder[2] > 0.0:
                raise InvalidInputError(
                    f"a tool envelope cylinder is (z0, z1, r) with z0 < z1 and r > 0 [m], got "
                    f"{cylinder!r}"
                )


class ZoneWatch:
    """Counts the points of depth frames that lie in the watched zone (the insertion zone,
    `margin` wider on each side), outside the tool.

    For a camera pose it works out once, for every pixel looked at, the depths between which
    its view ray is inside the zone (where the ray enters and leaves the box); a frame's
    points in the zone are then those whose depth lies in that interval.

    Parameters
    ----------
    settings : SceneStepSettings
        The zone, the tool's envelope and the pixel stride.
    """

    def __init__(self, settings: SceneStepSettings) -> None:
        self.settings = settings
        wider = np.array([settings.margin, settings.margin, 0.0])
        self._low = np.asarray(settings.zone_low) - wider
        self._high = np.asarray(settings.zone_high) + wider
        self._key: tuple[bytes, CameraIntrinsics] | None = None
        self._window: tuple[slice, slice] = (slice(0), slice(0))
        self._rays = np.zeros((0, 0, 3))
        self._near = self._far = np.zeros((0, 0))

    def count(
        self, frame: RGBDFrame, T_base_tool: Pose | None = None, T_base_bolt: Pose | None = None
    ) -> int:
        """How many points of `frame` are in the zone, outside the tool and the bolt let go.

        Parameters
        ----------
        frame : RGBDFrame
            A frame with depth [m] and its extrinsics (T_base_camera).
        T_base_tool : Pose, optional
            Where the tool is (None: unknown, nothing left out).
        T_base_bolt : Pose, optional
            Where the tool let go of the bolt (None: it holds it, or there is none): the
            `bolt_envelope` there is left out.

        Returns
        -------
        int
            The number of valid depth pixels (of those looked at: every `pixel_stride`-th,
            within the image window the zone projects to) whose point is in the zone and
            outside the tool's envelope (and the bolt's, where it was let go).

        Raises
        ------
        DeviceError
            If the frame has no extrinsics.
        """
        T = frame.T_base_camera
        if T is None:
            raise DeviceError("the scene signal needs the camera's extrinsics (T_base_camera)")
        key = (T.as_array().tobytes(), frame.intrinsics)
        if key != self._key:
            self._key = key
            self._look(frame.intrinsics, T)
        depth = frame.depth[self._window]
        inside = (depth > 0.0) & (depth >= self._near) & (depth <= self._far)
        if (T_base_tool is None and T_base_bolt is None) or not inside.any():
            return int(np.count_nonzero(inside))
        points = T.position + self._rays[inside] * depth[inside, None].astype(np.float64)
        robot = np.zeros(len(points), dtype=bool)
        if T_base_tool is not None:
            robot |= _in_cylinders(T_base_tool, points, self.settings.tool_envelope)
        if T_base_bolt is not None:
            robot |= _in_cylinders(T_base_bolt, points, (self.settings.bolt_envelope,))
        return int(np.count_nonzero(~robot))

    def _look(self, intrinsics: CameraIntrinsics, T_base_camera: Pose) -> None:
        """For a camera pose: the image window (rows, columns, subsampled) in which the zone
        can be seen, the view rays (h, w, 3) of its pixels in the base frame (the point at
        depth z is the camera's position + z · ray), and the depths [m] between which each
        ray is inside the zone (near > far where it misses)."""
        corners = np.array(list(itertools.product(*zip(self._low, self._high, strict=True))))
        local = T_base_camera.inverse().transform(corners)
        w, h = intrinsics.width, intrinsics.height
        if np.all(local[:, 2] > 0.0):
            pixels = intrinsics.project(local)
            u0, v0 = np.clip(np.floor(pixels.min(axis=0)).astype(int), 0, [w, h])
            u1, v1 = np.clip(np.ceil(pixels.max(axis=0)).astype(int) + 1, 0, [w, h])
        else:  # the camera is in or beside the zone: look at the whole image
            u0, v0, u1, v1 = 0, 0, w, h
        stride = self.settings.pixel_stride
        self._window = (slice(v0, v1, stride), slice(u0, u1, stride))
        v, u = np.mgrid[self._window]
        rays = quat_rotate(T_base_camera.quaternion, intrinsics.rays(u, v))
        with np.errstate(divide="ignore", invalid="ignore"):
            a = (self._low - T_base_camera.position) / rays
            b = (self._high - T_base_camera.position) / rays
        parallel = rays == 0.0  # a ray along a face: inside that slab or never
        within = (T_base_camera.position >= self._low) & (T_base_camera.position <= self._high)
        enter = np.where(parallel, np.where(within, -np.inf, np.inf), np.minimum(a, b))
        leave = np.where(parallel, np.where(within, np.inf, -np.inf), np.maximum(a, b))
        self._rays = rays
        self._near = np.maximum(enter.max(axis=-1), 0.0).astype(np.float32)
        self._far = leave.min(axis=-1).astype(np.float32)


def _in_cylinders(
    T_base_frame: Pose, points: NDArray, cylinders: tuple[tuple[float, float, float], ...]
) -> NDArray:
    """Which base-frame points (N, 3) [m] lie in any of the cylinders (z0, z1, r) [m] about
    the z axis of the frame at `T_base_frame`; (N,) bool."""
    local = T_base_frame.inverse().transform(points)
    radial = np.hypot(local[:, 0], local[:, 1])
    inside = np.zeros(len(points), dtype=bool)
    for z0, z1, radius in cylinders:
        inside |= (local[:, 2] >= z0) & (local[:, 2] <= z1) & (radial <= radius)
    return inside


def bar_holes(detections: HoleDetections, settings: SceneStepSettings) -> dict[int, NDArray] | None:
    """The holes of the bar in the gripper, if it is there.

    Parameters
    ----------
    detections : HoleDetections
        What the detector found in a frame.
    settings : SceneStepSettings
        `min_holes` and `min_confidence`.

    Returns
    -------
    dict of int to numpy.ndarray, (3,), or None
        The positions of the numbered holes with a base-frame pose and a confidence of at
        least `min_confidence` (base frame [m]), by index; None if fewer than `min_holes`.
    """
    holes = {
        i: np.array(h.T_base_hole.position)
        for i, h in detections.by_index().items()
        if h.confidence >= settings.min_confidence and h.T_base_hole is not None
    }
    return holes if len(holes) >= settings.min_holes else None


class SceneStepSignal(StepSignal, ZoneGuard):
    """The steps of the assembly seen by the camera and felt by the F/T sensor; a pedal
    press overrides. Also the guard that stops the robot for a hand in the zone.

    Parameters
    ----------
    camera : RGBDCamera
        The cell's camera (its frames carry T_base_camera); connected by whoever owns it.
    sensor : ForceTorqueSensor
        The wrist F/T sensor; connected by whoever owns it.
    clock : Clock
        The cell clock.
    pedal : StepSignal, optional
        A pedal whose press is a step at once; connected and closed with this signal.
    detector : Detector, optional
        Finds the bar's holes (default: the classical detector).
    settings : SceneStepSettings, optional
        Rates, the zone, thresholds and times (default: `SceneStepSettings()`).

    Attributes
    ----------
    occupied : bool or None
        Whether the last frame saw a hand in the zone (None: no frame yet since the step
        changed).
    trigger : str or None
        What gave the last step: "pedal" or "scene".
    frames : int
        Frames captured so far.
    """

    def __init__(
        self,
        camera: RGBDCamera,
        sensor: ForceTorqueSensor,
        clock: Clock,
        pedal: StepSignal | None = None,
        detector: Detector | None = None,
        settings: SceneStepSettings | None = None,
    ) -> None:
        self.camera, self.sensor, self.clock, self.pedal = camera, sensor, clock, pedal
        self.detector = detector or ClassicalHoleDetector()
        self.settings = settings or SceneStepSettings()
        self.occupied: bool | None = None
        self.trigger: str | None = None
        self.frames = 0
        self._axis = quat_rotate(
            quat_conjugate(sensor.T_tool_sensor.quaternion), [0.0, 0.0, 1.0]
        )  # the bolt's axis in the sensor frame
        self._zone = ZoneWatch(self.settings)
        self._tool: Pose | None = None
        self._bolt: Pose | None = None  # where the tool let go of the bolt
        self._step: Step | None = None
        self._reset()

    def _reset(self) -> None:
        self._last_frame = -math.inf
        self._since: float | None = None  # WAIT_FOR_BAR: bar still and zone clear since
        self._holes: dict[int, NDArray] | None = None
        self._clear_since: float | None = None  # HOLD: zone clear since
        self._quiet_since: float | None = None  # HOLD: both felt and quiet since
        self._readings: list[NDArray] = []
        self._baseline: NDArray | None = None
        self._pushed = self._twisted = False
        self.occupied = None

    def connect(self) -> None:
        """Connect the pedal, if any (the camera and the sensor are the cell's)."""
        if self.pedal is not None:
            self.pedal.connect()

    def close(self) -> None:
        """Close the pedal, if any, and forget the step."""
        if self.pedal is not None:
            self.pedal.close()
        self._step = None
        self._reset()

    def on_event(self, event: Event) -> None:
        """Follow the session: the step it waits in (`StepChanged` of the assembly) and where
        the tool is (`CycleSample`); subscribe this to the session's bus.

        Parameters
        ----------
        event : Event
            Any event of the session.
        """
        if isinstance(event, CycleSample):
            self._tool = event.state.tool
        elif isinstance(event, StepChanged) and event.session == "assembly":
            step = Step(event.step)
            if step is Step.RELEASE:
                self._bolt = self._tool
            elif step is Step.WAIT_FOR_BAR:
                self._bolt = None
            self._step = step if step in (Step.WAIT_FOR_BAR, Step.HOLD) else None
            self._reset()

    def poll(self) -> StepEvent | None:
        """A step now, or None: a pedal press, else what the scene shows (module docstring).

        Returns
        -------
        StepEvent or None
            The step at the cell clock's time.
        """
        if self.pedal is not None and (press := self.pedal.poll()) is not None:
            self.trigger = "pedal"
            self._reset()
            return press
        if self._step is None:
            return None
        now = self.clock.now()
        if self._step is Step.HOLD:
            self._feel(now)
        if now - self._last_frame < self.settings.frame_period:
            return None
        frame = self._look(now)
        if self._step is Step.WAIT_FOR_BAR:
            since = self._see_bar(frame, now)
        else:
            if self.occupied:
                self._clear_since = None
            elif self._clear_since is None:
                self._clear_since = now
            since = None
            if self._clear_since is not None and self._quiet_since is not None:
                since = max(self._clear_since, self._quiet_since)
        if since is None or now - since < self.settings.clear_time:
            return None
        self.trigger = "scene"
        self._reset()
        return StepEvent(now)

    def hand_in_zone(self, fresh: bool = False) -> bool:
        """Whether a hand is in the zone: from a new frame if the last is `frame_period` old
        (or `fresh`), else from the last.

        Parameters
        ----------
        fresh : bool
            Capture a new frame now, whatever the rate.

        Returns
        -------
        bool
        """
        now = self.clock.now()
        if fresh or self.occupied is None or now - self._last_frame >= self.settings.frame_period:
            self._look(now)
        return bool(self.occupied)

    def _look(self, now: float) -> RGBDFrame:
        """Capture a frame and see whether a hand is in the zone."""
        self._last_frame = now
        frame = self.camera.capture()
        self.frames += 1
        count = self._zone.count(frame, self._tool, self._bolt)
        self.occupied = count >= self.settings.occupied_pixels
        return frame

    def _see_bar(self, frame: RGBDFrame, now: float) -> float | None:
        """WAIT_FOR_BAR on a new frame: since when the bar is still and the zone clear."""
        holes = None if self.occupied else bar_holes(self.detector(frame), self.settings)
        if holes is None:
            self._since, self._holes = None, None
            return None
        if self._holes is None or not _same_holes(holes, self._holes, self.settings):
            self._since, self._holes = now, holes
        return self._since

    def _feel(self, now: float) -> None:
        """HOLD on every poll: the push and the twist felt, and since when it is quiet."""
        s = self.settings
        values = self.sensor.read().as_array()
        if self._baseline is None:
            self._readings.append(values)
            if len(self._readings) >= s.baseline_readings:
                self._baseline = np.mean(self._readings, axis=0)
            return
        change = values - self._baseline
        force, torque = change[:3], change[3:]
        self._pushed |= abs(float(force @ self._axis)) > s.push_threshold
        self._twisted |= abs(float(torque @ self._axis)) > s.twist_threshold
        quiet = np.linalg.norm(force) < s.quiet_force and np.linalg.norm(torque) < s.quiet_torque
        if not (self._pushed and self._twisted and quiet):
            self._quiet_since = None
        elif self._quiet_since is None:
            self._quiet_since = now

    def wait(self, timeout: float) -> StepEvent | None:
        """Let the cell clock run for up to `timeout` [s] until a step; None if none came.

        Parameters
        ----------
        timeout : float
            The longest wait [s].

        Returns
        -------
        StepEvent or None
        """
        end = self.clock.now() + positive_float("timeout", timeout)
        while (event := self.poll()) is None:
            now = self.clock.now()
            if now >= end - 1e-9:
                return None
            self.clock.sleep(min(WAIT_POLL, end - now))
        return event


def _same_holes(a: dict[int, NDArray], b: dict[int, NDArray], settings: SceneStepSettings) -> bool:
    """Whether two sets of holes (index → position [m]) are the same holes, none moved more
    than `settings.still_tolerance`."""
    return a.keys() == b.keys() and all(
        float(np.linalg.norm(a[i] - b[i])) <= settings.still_tolerance for i in a
    )
