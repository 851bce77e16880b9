"""A rerun record of a session: a subscriber of its event stream (`hrca.cell.events`) that
writes a .rrd file (rerun-sdk, headless: a `RecordingStream` of its own saving to the file,
never rerun's global stream), which `hrca view` or ``rerun FILE.rrd`` opens.

What it records, where (`hrca.cell.rerun_layout`) and at what rate:

- every cycle: the wrench in the sensor frame (force, torque, |F|; cycles without a reading
  are left out, a NaN is kept as it is: a gap in the plot) and the tool's speed;
- subsampled to `link_rate` (50 Hz by default; the first and last cycles always): the arm's
  bodies (their geoms once, from the twin's MuJoCo model, posed by its kinematics from the
  measured joints, the real cell's too), the force as an arrow at the sensor in the base
  frame, the measured and the commanded tool paths (one segment per sample, which the
  blueprint shows from the start to the time cursor), and in the twin the truth (bar,
  fixture, bolt, the worker's hand);
- as they come: the planned path, each camera frame with the holes found
  (`hrca.cell.rerun_frame`), and steps, messages, safety stops and the end in a text log.

Cycles are buffered and sent as columns (`send_columns`) every `flush_every` cycles and at
the session's end. The file is written as the session runs, so a record cut short by a
crash is still readable up to its last block. The recorder never raises into the session: a
failure is logged once per kind of event and that event is dropped.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from hrca.cell import rerun_layout as layout
from hrca.cell.events import (
    CycleSample,
    Event,
    EventBus,
    FrameCaptured,
    Message,
    PathPlanned,
    SafetyStop,
    SessionEnded,
    StepChanged,
)
from hrca.cell.rerun_bodies import ModelBodies, arm_bodies, site_in_site
from hrca.cell.rerun_frame import log_frame
from hrca.errors import FileWriteError
from hrca.files import make_folder
from hrca.geometry import Pose, quat_multiply, quat_rotate
from hrca.sim.hand_body import HAND_NAME
from hrca.validation import positive_float

if TYPE_CHECKING:
    import mujoco

    from hrca.sim.cell import SimCell

log = logging.getLogger(__name__)

#: The twin's bodies recorded as its truth, where the model has them.
TRUTH_BODIES = ("fixture", "bar", "bolt", HAND_NAME)
#: Length of the force arrow per newton [m/N].
FORCE_SCALE = 0.005
#: Colours (RGB) of the measured and commanded paths, the plan, the true holes.
MEASURED_COLOUR, COMMANDED_COLOUR = (40, 120, 255), (255, 200, 0)
PLAN_COLOUR, TRUTH_COLOUR = (200, 0, 200), (0, 200, 80)


class RerunRecorder:
    """Records a session's events to the .rrd file `path` (replaced if it exists).

    Parameters
    ----------
    path : Path
        The .rrd file to write (its folder is made).
    name : str
        The recording's name in the viewer.
    model : mujoco.MjModel, optional
        The arm's model (default: the twin's, with the default tool); `attach_twin` replaces
        it by the twin cell's own if no cycle was recorded yet.
    T_tool_sensor : Pose, optional
        The F/T sensor's frame in the tool frame, to draw the force in the base frame
        (default: the model's, its site ft in site tcp; give the cell file's on a real cell).
    link_rate : float
        Rate [Hz] of the bodies, paths, force arrow and truth.
    flush_every : int
        Cycles buffered before they are sent.

    Raises
    ------
    HrcaError
        If rerun-sdk is not installed, or the file cannot be written there.
    """

    def __init__(
        self,
        path: str | Path,
        name: str = "hrca",
        model: mujoco.MjModel | None = None,
        T_tool_sensor: Pose | None = None,
        link_rate: float = 50.0,
        flush_every: int = 500,
    ) -> None:
        self._rerun = layout.import_rerun()
        self.path = make_folder(path)
        self.period = 1.0 / positive_float("link rate [Hz]", link_rate)
        self.flush_every = max(1, int(flush_every))
        self._model, self._T_tool_sensor = model, T_tool_sensor
        self._arm: ModelBodies | None = None
        self._truth: ModelBodies | None = None
        self._cell: SimCell | None = None
        self._cycles: list[tuple[float, NDArray, NDArray | None]] = []
        self._links: list[dict[str, Any]] = []
        self._last_cycle: CycleSample | None = None
        self._last_link = -np.inf
        self._previous: tuple[float, NDArray] | None = None  # the last cycle sent (speed)
        self._path_ends: dict[str, NDArray] = {}  # the last point of each path sent
        self._failed: set[str] = set()
        self._buses: list[tuple[EventBus, Any]] = []
        self._closed = False
        rr = self._rerun
        self.recording = rr.RecordingStream("hrca")
        self.recording.set_log_time_enabled(False)
        self.recording.set_log_tick_enabled(False)
        try:
            self.recording.save(self.path, default_blueprint=layout.blueprint(rr))
        except RuntimeError as error:  # rerun's own, e.g. "Failed to create file"
            raise FileWriteError(f"cannot write {path}: {error}") from error
        self.recording.send_recording_name(name)
        self.recording.log(layout.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for entity, names in ((layout.FORCE, "xyz"), (layout.TORQUE, "xyz")):
            prefix = "F" if entity == layout.FORCE else "T"
            series = rr.SeriesLines(names=[f"{prefix}{axis}" for axis in names])
            self.recording.log(entity, series, static=True)
        self.recording.log(layout.FORCE_NORM, rr.SeriesLines(names=["|F|"]), static=True)
        self.recording.log(layout.SPEED, rr.SeriesLines(names=["tool speed"]), static=True)
        for entity, colour in (
            (layout.MEASURED_PATH, MEASURED_COLOUR),
            (layout.COMMANDED_PATH, COMMANDED_COLOUR),
        ):
            style = rr.LineStrips3D.from_fields(colors=[colour], radii=0.0005)
            self.recording.log(entity, style, static=True)

    def attach(self, events: EventBus) -> RerunRecorder:
        """Subscribe to `events` (once: attaching to it again changes nothing); returns the
        recorder."""
        if all(bus is not events for bus, _ in self._buses):
            self._buses.append((events, events.subscribe(self)))
        return self

    def attach_twin(self, cell: SimCell, events: EventBus | None = None) -> RerunRecorder:
        """Record the twin's truth from `cell` (its bar, fixture, bolt and hand with their
        geoms and poses, the true holes in the bar), draw the arm with the cell's own model
        (if no cycle was recorded yet), and subscribe to `events` where given: the signature
        of `assemble_in_twin`'s and `teach_in_twin`'s `scenario` hook."""
        self._cell = cell
        if self._arm is None:
            self._model = cell.model
        names = [n for n in TRUTH_BODIES if _has_body(cell.model, n)]
        self._truth = ModelBodies(cell.model, names)
        self._truth.log_geoms(self.recording, self._rerun, layout.TRUTH)
        self._log_true_holes(cell)
        if events is not None:
            self.attach(events)
        return self

    def __call__(self, event: Event) -> None:
        """Record `event` (the bus's subscriber); never raises."""
        if not self._closed:
            self._guarded(type(event).__name__, self._record, event)

    def close(self) -> None:
        """Send what is buffered, stop listening and finish the file (idempotent; a failure
        to send is logged, as in a session)."""
        if self._closed:
            return
        for _, unsubscribe in self._buses:
            unsubscribe()
        self._guarded("last block", self._finish)
        self._closed = True
        self.recording.flush()
        self.recording.disconnect()

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _guarded(self, what: str, call: Any, *arguments: Any) -> None:
        """`call(*arguments)`, a failure logged (once per `what`) instead of raised."""
        try:
            call(*arguments)
        except Exception as error:
            if what not in self._failed:
                self._failed.add(what)
                log.warning("rerun record %s: a %s was not recorded: %s", self.path, what, error)

    def _record(self, event: Event) -> None:
        rr, recording = self._rerun, self.recording
        if isinstance(event, CycleSample):
            self._cycle(event)
            return
        recording.set_time(layout.TIMELINE, duration=event.time)
        if isinstance(event, FrameCaptured):
            log_frame(recording, rr, event)
        elif isinstance(event, PathPlanned):
            strip = rr.LineStrips3D([event.positions], colors=[PLAN_COLOUR], radii=0.0008)
            recording.log(layout.PLAN, strip)
            T = event.T_base_hole
            recording.log(
                f"{layout.PLAN}/hole",
                rr.Transform3D(translation=T.position, quaternion=layout.xyzw(T.quaternion)),
                rr.TransformAxes3D(0.02),
            )
        elif isinstance(event, StepChanged):
            text = f"{event.session}: {event.step}: {event.prompt}"
            recording.log(layout.LOG, rr.TextLog(text, level=rr.TextLogLevel.INFO))
        elif isinstance(event, Message):
            level = {"warning": rr.TextLogLevel.WARN, "error": rr.TextLogLevel.ERROR}
            text = rr.TextLog(event.text, level=level.get(event.level, rr.TextLogLevel.INFO))
            recording.log(layout.LOG, text)
        elif isinstance(event, SafetyStop):
            text = f"safety stop: {event.reason}"
            recording.log(layout.LOG, rr.TextLog(text, level=rr.TextLogLevel.ERROR))
        elif isinstance(event, SessionEnded):
            self._finish()
            recording.set_time(layout.TIMELINE, duration=event.time)
            level = rr.TextLogLevel.INFO if event.success else rr.TextLogLevel.WARN
            text = f"{event.session} ended ({'success' if event.success else 'failure'}): "
            recording.log(layout.LOG, rr.TextLog(text + event.message, level=level))

    def _cycle(self, event: CycleSample) -> None:
        wrench = None if event.wrench is None else event.wrench.as_array()
        self._cycles.append((event.time, event.state.tool.position.copy(), wrench))
        self._last_cycle = event
        if event.time - self._last_link >= self.period - 1e-9:
            self._sample_links(event)
        if len(self._cycles) >= self.flush_every:
            self._flush()

    def _sample_links(self, event: CycleSample) -> None:
        """Keep `event` for the link-rate entities, the truth read now."""
        self._last_link = event.time
        wrench = None if event.wrench is None else event.wrench.as_array()
        sample = {
            "time": event.time,
            "joints": np.asarray(event.state.joints, dtype=np.float64)[:6].copy(),
            "tool": event.state.tool,
            "command": event.command.position.copy(),
            "wrench": wrench,
        }
        if self._truth is not None and self._cell is not None:
            sample["truth"] = self._truth.poses_in(self._cell.data)
        self._links.append(sample)

    def _finish(self) -> None:
        """The last cycle as a link sample (the final pose), then everything sent."""
        last = self._last_cycle
        if last is not None and last.time > self._last_link:
            self._sample_links(last)
        self._flush()

    def _flush(self) -> None:
        cycles, links = self._cycles, self._links
        self._cycles, self._links = [], []
        if cycles:
            self._send_series(cycles)
        if links:
            self._send_links(links)

    def _send_series(self, cycles: list[tuple[float, NDArray, NDArray | None]]) -> None:
        rr, recording = self._rerun, self.recording
        times = np.array([c[0] for c in cycles])
        with_wrench = [i for i, c in enumerate(cycles) if c[2] is not None]
        if with_wrench:
            wrenches = np.array([cycles[i][2] for i in with_wrench])
            index = [rr.TimeColumn(layout.TIMELINE, duration=times[with_wrench])]
            for entity, values in (
                (layout.FORCE, wrenches[:, :3]),
                (layout.TORQUE, wrenches[:, 3:]),
                (layout.FORCE_NORM, np.linalg.norm(wrenches[:, :3], axis=1)),
            ):
                recording.send_columns(entity, index, rr.Scalars.columns(scalars=values))
        positions = np.array([c[1] for c in cycles])
        if self._previous is not None:
            times = np.concatenate(([self._previous[0]], times))
            positions = np.concatenate(([self._previous[1]], positions))
        self._previous = (times[-1], positions[-1])
        dt = np.diff(times)
        fresh = dt > 0.0  # a repeated state (a reply lost on the link) has no speed
        if fresh.any():
            speed = np.linalg.norm(np.diff(positions, axis=0), axis=1)[fresh] / dt[fresh]
            index = [rr.TimeColumn(layout.TIMELINE, duration=times[1:][fresh])]
            recording.send_columns(layout.SPEED, index, rr.Scalars.columns(scalars=speed))

    def _send_links(self, links: list[dict[str, Any]]) -> None:
        rr, recording = self._rerun, self.recording
        arm = self._arm_bodies()
        times = np.array([s["time"] for s in links])
        index = [rr.TimeColumn(layout.TIMELINE, duration=times)]
        positions, quaternions = arm.poses_from_joints(np.array([s["joints"] for s in links]))
        _send_poses(rr, recording, layout.ROBOT, arm.names, index, positions, quaternions)
        if self._truth is not None and all("truth" in s for s in links):
            truth_p = np.array([s["truth"][0] for s in links])
            truth_q = np.array([s["truth"][1] for s in links])
            names = self._truth.names
            _send_poses(rr, recording, layout.TRUTH, names, index, truth_p, truth_q)
        self._send_force_arrows(links)
        for entity, points in (
            (layout.MEASURED_PATH, np.array([s["tool"].position for s in links])),
            (layout.COMMANDED_PATH, np.array([s["command"] for s in links])),
        ):
            # One segment per sample, from the one before (the blueprint shows all of them
            # up to the time cursor: the path so far).
            starts = np.concatenate(([self._path_ends.get(entity, points[0])], points[:-1]))
            self._path_ends[entity] = points[-1]
            segments = np.stack((starts, points), axis=1)
            recording.send_columns(entity, index, rr.LineStrips3D.columns(strips=segments))

    def _send_force_arrows(self, links: list[dict[str, Any]]) -> None:
        """The force at the sensor's origin, in the base frame (T_base_tool · T_tool_sensor),
        FORCE_SCALE m/N long; samples without a finite reading are left out."""
        rr = self._rerun
        rows = [s for s in links if s["wrench"] is not None and np.all(np.isfinite(s["wrench"]))]
        if not rows:
            return
        T_tool_sensor = self._sensor_in_tool()
        p_tool = np.array([s["tool"].position for s in rows])
        q_tool = np.array([s["tool"].quaternion for s in rows])
        q_sensor = quat_multiply(q_tool, T_tool_sensor.quaternion)
        origins = p_tool + quat_rotate(q_tool, T_tool_sensor.position)
        force = np.array([s["wrench"][:3] for s in rows])
        index = [rr.TimeColumn(layout.TIMELINE, duration=[s["time"] for s in rows])]
        vectors = FORCE_SCALE * quat_rotate(q_sensor, force)
        columns = rr.Arrows3D.columns(vectors=vectors, origins=origins)
        self.recording.send_columns(layout.WRENCH, index, columns)

    def _arm_bodies(self) -> ModelBodies:
        """The arm's bodies, made and their geoms logged at the first use."""
        if self._arm is None:
            model = self._model
            if model is None:
                from hrca.sim.model import cell_model
                from hrca.sim.scene import sample_scene

                model = cell_model(sample_scene(0))
            self._model = model
            self._arm = ModelBodies(model, arm_bodies(model))
            self._arm.log_geoms(self.recording, self._rerun, layout.ROBOT)
        return self._arm

    def _sensor_in_tool(self) -> Pose:
        if self._T_tool_sensor is None:
            self._T_tool_sensor = site_in_site(self._arm_bodies().model, "tcp", "ft")
        return self._T_tool_sensor

    def _log_true_holes(self, cell: SimCell) -> None:
        """The true holes in the bar's frame, static under the bar's entity (which moves with
        the bar): centres, labels and axes."""
        rr = self._rerun
        holes = replace(cell.scene, T_base_bar=Pose()).hole_poses()
        centres = np.array([h.position for h in holes])
        axes = quat_rotate(np.array([h.quaternion for h in holes]), np.array([0.0, 0.0, 1.0]))
        self.recording.log(
            layout.TRUTH_HOLES,
            rr.Points3D(
                centres,
                radii=cell.scene.bar.hole_radius,
                colors=[TRUTH_COLOUR],
                labels=[f"true {i}" for i in range(len(holes))],
            ),
            rr.Arrows3D(origins=centres, vectors=0.03 * axes, colors=[TRUTH_COLOUR]),
            static=True,
        )


def _send_poses(
    rr: ModuleType,
    recording: Any,
    root: str,
    names: tuple[str, ...],
    index: list[Any],
    positions: NDArray,
    quaternions: NDArray,
) -> None:
    """One Transform3D column per body ``root/<name>``: positions (N, B, 3) [m], quaternions
    (N, B, 4) (w, x, y, z), base frame."""
    for b, name in enumerate(names):
        columns = rr.Transform3D.columns(
            translation=positions[:, b], quaternion=layout.xyzw(quaternions[:, b])
        )
        recording.send_columns(f"{root}/{name}", index, columns)


def _has_body(model: mujoco.MjModel, name: str) -> bool:
    try:
        model.body(name)
    except KeyError:
        return False
    return True
