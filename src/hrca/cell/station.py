"""The operator station: one cell (`hrca.cell.station_cell`: the twin or a real one) run for
a front end such as the browser panel. It owns a worker thread that runs one job at a time
(a teaching session, learning, assemblies, a look), follows every session's events into
one consistent state that any thread may read (`view`), and takes the operator's actions
from any thread: the pedal, the STOP, teaching, learning, choosing the skill and the target,
assembling.

Safety: the STOP (`stop`) latches at once and holds the robot at its next cycle (through
`LatchedRobot`); no job starts while it, or a safety stop a session reported, is latched;
both wait for the operator's reset. A press of the virtual pedal counts only for the step
the page showed (`SharedPedal`). When the last front end goes away while a session runs
(a reload, a closed browser), the STOP latches: nobody would see the robot move.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.run_folder import write_run
from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskSettings
from hrca.cell.devices import CellDevices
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
    Subscriber,
)
from hrca.cell.operator_stop import LatchedRobot, StopLatch
from hrca.cell.shared_pedal import SharedPedal
from hrca.cell.station_cell import StationCell, Truth
from hrca.control.admittance import SafetyLimits
from hrca.devices import RGBDFrame
from hrca.episodes.dataset import Episode, EpisodeDataset
from hrca.errors import HrcaError
from hrca.geometry import Pose
from hrca.hardware.clock import WallClock
from hrca.vision.detections import HoleDetections
from hrca.vision.pipeline import Detector

log = logging.getLogger(__name__)

#: The steps in which the session waits for the pedal.
PEDAL_STEPS = ("wait_for_start", "teaching", "wait_for_bar", "hold")
#: The longest N of `assemble`.
MAX_RUNS = 100
DISCONNECTED = "the panel lost its last browser while the robot ran (a reload or a closed tab)"


@dataclass(frozen=True)
class HoleMark:
    """A hole found, as drawn on the camera image: its number (None: not numbered), the
    centre (u, v) and rim radius [px], its confidence in [0, 1], and whether it is the
    target."""

    index: int | None
    u: float
    v: float
    radius_px: float
    confidence: float
    target: bool


@dataclass(frozen=True)
class RunRow:
    """One assembly in the results table: its number, the target hole, the localisation error
    [mm] (the twin only), whether it succeeded, how it ended, and its run folder (relative to
    the station's folder)."""

    run: int
    hole: int | None
    localization_error_mm: float | None
    success: bool
    message: str
    folder: str


@dataclass(frozen=True)
class StationView:
    """The station's state at one moment, for a front end to draw (`entered`: the steps the
    last session went through, in order, however briefly; `pedal_presses`: the last 20 presses
    taken, of `presses_taken` in all). Times are station times
    [s] (wall seconds since the station started); paths and poses base frame [m]; messages
    numbered in the order they were said (the last 50)."""

    cell: str
    job: str | None
    session: str | None
    step: str
    entered: tuple[str, ...]
    step_number: int
    prompt: str
    failure: str | None
    stop: str | None
    safety_stops: tuple[tuple[float, str], ...]
    pedal_presses: tuple[tuple[float, str], ...]
    presses_taken: int
    messages: tuple[tuple[int, str], ...]
    frame_number: int
    image: NDArray | None
    marks: tuple[HoleMark, ...]
    target: int | None
    history: NDArray
    force_limit: float
    impact_limit: float
    ktc_force_limit: float
    speed_limit: float
    links: NDArray | None
    plan: NDArray | None
    path: NDArray
    holes_found: tuple[Pose, ...]
    truth: Truth | None
    takes: tuple[str, ...]
    skills: tuple[str, ...]
    skill: str | None
    results: tuple[RunRow, ...]

    @property
    def waits_for_pedal(self) -> bool:
        """Whether the session waits for the pedal now."""
        return self.job is not None and self.step in PEDAL_STEPS


@dataclass
class _State:
    """What the worker thread and the event handler write, under the station's lock."""

    job: str | None = None
    session: str | None = None
    step: str = "idle"
    entered: list[str] = field(default_factory=list)
    prompt: str = "Start a demonstration, or choose a skill and assemble."
    failure: str | None = None
    safety_stops: list[tuple[float, str]] = field(default_factory=list)
    pedal_presses: deque = field(default_factory=lambda: deque(maxlen=20))
    presses_taken: int = 0
    messages: deque = field(default_factory=lambda: deque(maxlen=50))
    frame_number: int = 0
    image: NDArray | None = None
    marks: tuple[HoleMark, ...] = ()
    detections: HoleDetections | None = None
    history: deque = field(default_factory=deque)
    links: NDArray | None = None
    plan: NDArray | None = None
    path: list[NDArray] = field(default_factory=list)
    truth: Truth | None = None
    results: list[RunRow] = field(default_factory=list)


class Station:
    """An operator station on `cell`, keeping its files in `folder`.

    Parameters
    ----------
    make_cell : callable
        Makes the twin or a real cell (called on the station's worker thread, which then
        does everything with it: the twin's renderer lives on the thread that made it).
    folder : Path
        The cell folder: demonstrations in demos/ (a dataset of episodes,
        `hrca.episodes.dataset`), skills in skills/, run folders in runs/ (nothing is read or
        written outside it).
    detector : Detector
        Finds the holes.
    settings : TaskSettings, optional
        How assemblies run.
    subscribers : sequence of Subscriber
        Also hear every session's events (e.g. a rerun recorder).
    history : float
        How much of the wrench and the tool speed `view` keeps [s].
    limits : SafetyLimits, optional
        The KTC's limits drawn with the plots (the cell's; the defaults otherwise).
    record : bool
        Write a rerun record of every session beside its files: demos/episode_NNNN.rrd,
        runs/run_NNN/run.rrd (`hrca view` opens them).
    """

    def __init__(
        self,
        make_cell: Callable[[], StationCell],
        folder: Path,
        detector: Detector,
        settings: TaskSettings | None = None,
        subscribers: Sequence[Subscriber] = (),
        history: float = 10.0,
        limits: SafetyLimits | None = None,
        record: bool = False,
    ) -> None:
        self.folder, self.detector = Path(folder), detector
        self.cell: StationCell | None = None
        self.cell_name = "starting"
        self.settings = settings or TaskSettings()
        self.limits = limits or SafetyLimits()
        self.subscribers = tuple(subscribers)
        self.record = record
        self.history = history
        for sub in ("skills", "runs"):
            (self.folder / sub).mkdir(parents=True, exist_ok=True)
        #: The demonstrations: a dataset of episodes (`hrca episodes` reads it too).
        self.dataset = EpisodeDataset(self.folder / "demos", create=True)
        self._lock = threading.Lock()
        self._state = _State()
        self._t0 = time.monotonic()
        self.stop_latch = StopLatch()
        self.pedal = SharedPedal(None, WallClock(), self._on_press)
        self._intrinsics = None
        self._skill: str | None = None
        self._target: int | None = None
        self._clients = 0
        self._said = 0
        self._last_link = self._last_sample = -np.inf
        self._last_position: NDArray | None = None
        self._last_time = 0.0
        self._jobs: queue.Queue[tuple[str, Callable[[], None]] | None] = queue.Queue()
        self._worker = threading.Thread(target=self._work, name="hrca-station", daemon=True)
        self._worker.start()
        self._state.job = "starting"
        self._jobs.put(("starting", lambda: self._start(make_cell)))

    # -- reading -------------------------------------------------------------------------------

    def now(self) -> float:
        """Station time [s]."""
        return time.monotonic() - self._t0

    def view(self) -> StationView:
        """The state now (a copy: safe to read from any thread)."""
        with self._lock:
            s = self._state
            start = self.now() - self.history
            rows = [r for r in s.history if r[0] >= start]
            return StationView(
                cell=self.cell_name,
                job=s.job,
                session=s.session,
                step=s.step,
                entered=tuple(s.entered),
                step_number=self.pedal.step,
                prompt=s.prompt,
                failure=s.failure,
                stop=self.stop_latch.reason,
                safety_stops=tuple(s.safety_stops),
                pedal_presses=tuple(s.pedal_presses),
                presses_taken=s.presses_taken,
                messages=tuple(s.messages),
                frame_number=s.frame_number,
                image=s.image,
                marks=s.marks,
                target=self._target,
                history=np.array(rows).reshape(-1, 6),
                force_limit=self.settings.force_limit,
                impact_limit=self.settings.impact_limit,
                ktc_force_limit=self.limits.force_limit,
                speed_limit=self.limits.speed,
                links=s.links,
                plan=s.plan,
                path=np.array(s.path).reshape(-1, 3),
                holes_found=tuple(
                    h.T_base_hole
                    for h in (s.detections.holes if s.detections else ())
                    if h.T_base_hole is not None
                ),
                truth=s.truth,
                takes=tuple(self._takes()),
                skills=tuple(self._skills()),
                skill=self._skill,
                results=tuple(s.results),
            )

    # -- the operator's actions (any thread) ---------------------------------------------------

    def stop(self, reason: str = "the operator pressed STOP") -> None:
        """Latch the STOP: the robot holds at its next cycle, until `reset_stop`."""
        self.stop_latch.latch(reason)
        self._say("warning", f"STOP: {reason}")

    def reset_stop(self) -> str | None:
        """Release the STOP (None), or why not (a job still winding down)."""
        if self.stop_latch.reason is None:
            return "the STOP is not latched"
        if self._state.job is not None:
            return "the session is still ending; reset once it has stopped"
        self.stop_latch.reset()
        self._say("info", "STOP reset")
        return None

    def reset_safety(self) -> str | None:
        """Acknowledge the latched safety stops (None), or why not."""
        with self._lock:
            if not self._state.safety_stops:
                return "no safety stop is latched"
            if self._state.job is not None:
                return "the session is still ending; reset once it has stopped"
            self._state.safety_stops.clear()
        self._say("info", "safety stops reset")
        return None

    def press_pedal(self, step_number: int) -> str | None:
        """The virtual pedal, pressed on a page that showed step `step_number` (None if the
        press was taken; else why not)."""
        with self._lock:
            waiting = self._state.job is not None and self._state.step in PEDAL_STEPS
        if not waiting:
            return "no step waits for the pedal now"
        return self.pedal.press(step_number)

    def end_demonstration(self) -> str | None:
        """End the demonstration under way (a press of the pedal while teaching)."""
        view = self.view()
        if view.step != "teaching" or view.job is None:
            return "no demonstration is being recorded"
        return self.press_pedal(view.step_number)

    def teach(self) -> str | None:
        """Start a demonstration, a new episode (the pedal then starts and ends the
        recording)."""
        return self._submit("teaching", lambda: self._teach_episode(None))

    def discard_take(self) -> str | None:
        """Delete the last demonstration (None), or why not."""
        last = self._last_take()
        if last is None:
            return "there is no take to discard"
        if self._state.job is not None:
            return f"busy: {self._state.job}"
        self.dataset.delete(last.index)
        self._say("info", f"discarded {last.path.name}")
        return None

    def rerecord(self) -> str | None:
        """Record the last take again: the new one replaces it once it is complete (an
        unfinished one is kept as an episode of its own)."""
        last = self._last_take()
        if last is None:
            return "there is no take to re-record"
        return self._submit("teaching", lambda: self._teach_episode(last.index))

    def learn(self) -> str | None:
        """Learn a skill from the last take and choose it."""
        last = self._last_take()
        if last is None:
            return "record a demonstration first"
        return self._submit("learning", lambda: self._learn(last))

    def select_skill(self, name: str) -> str | None:
        """Choose the saved skill `name` (one of `view().skills`)."""
        if name not in self._skills():
            return f"no skill {name!r} in {self.folder / 'skills'}"
        self._skill = name
        self._say("info", f"skill {name} chosen")
        return None

    def choose_target(self, hole: int | None) -> None:
        """The hole of the next assemblies (None: at random among those found)."""
        self._target = None if hole is None else int(hole)

    def choose_target_at(self, u: float, v: float, within: float = 30.0) -> str | None:
        """Choose the hole drawn nearest pixel (u, v) of the image shown, within `within`
        [px]."""
        marks = [m for m in self._state.marks if m.index is not None]
        if not marks:
            return "no numbered hole is shown: look first"
        mark = min(marks, key=lambda m: np.hypot(m.u - u, m.v - v))
        if np.hypot(mark.u - u, mark.v - v) > within + mark.radius_px:
            return "no hole there"
        self.choose_target(mark.index)
        self._mark(self._state.detections, mark.index)
        return None

    def look(self) -> str | None:
        """Capture a frame now and find the holes in it (to choose the target)."""
        return self._submit("looking", self._look)

    def assemble(self, runs: int = 1) -> str | None:
        """Run the assembly `runs` times with the chosen skill."""
        if not 1 <= runs <= MAX_RUNS:
            return f"runs must be 1 to {MAX_RUNS}, got {runs}"
        if self._skill is None:
            return "choose or learn a skill first"
        return self._submit("assembly", lambda: self._assemble(runs))

    def client_connected(self) -> None:
        """A front end came (a page opened)."""
        with self._lock:
            self._clients += 1

    def client_disconnected(self) -> None:
        """A front end went; with none left while a session runs, the STOP latches."""
        with self._lock:
            self._clients = max(0, self._clients - 1)
            alone = self._clients == 0 and self._state.job not in (None, "learning", "looking")
        if alone:
            self.stop(DISCONNECTED)

    def close(self, timeout: float = 10.0) -> None:
        """Stop the robot if it runs, end the worker and let go of the cell."""
        if self._state.job is not None:
            self.stop("the station is closing")
        self._jobs.put(None)
        self._worker.join(timeout)

    # -- the worker thread ---------------------------------------------------------------------

    def _submit(self, name: str, job: Callable[[], None]) -> str | None:
        if self.cell is None and name != "starting":
            return f"the cell is {self.cell_name}"
        if self.stop_latch.reason is not None:
            return f"the STOP is latched ({self.stop_latch.reason}): reset it first"
        with self._lock:
            if self._state.safety_stops:
                return "a safety stop is latched: look at it and reset it first"
            if self._state.job is not None:
                return f"busy: {self._state.job}"
            self._state.job = name
        self._jobs.put((name, job))
        return None

    def _start(self, make_cell: Callable[[], StationCell]) -> None:
        try:
            self.cell = make_cell()
        except HrcaError as error:
            self.cell_name = f"not started: {error}"
            raise
        self.cell_name = self.cell.name
        self.cell.on_live = self._live
        self._refresh_truth()

    def _work(self) -> None:
        try:
            self._run_jobs()
        finally:
            if self.cell is not None:
                self.cell.close()

    def _cell(self) -> StationCell:
        """The cell (jobs run only once it started: `_submit` says so otherwise)."""
        assert self.cell is not None
        return self.cell

    def _run_jobs(self) -> None:
        while (item := self._jobs.get()) is not None:
            name, job = item
            try:
                job()
            except HrcaError as error:
                self._fail(str(error))
            except Exception as error:  # a bug must not leave the panel saying "busy"
                log.exception("the station's %s job failed", name)
                self._fail(f"{type(error).__name__}: {error}")
            finally:
                with self._lock:
                    self._state.job = None
                    self._state.session = None

    def _bus(self) -> EventBus:
        bus = EventBus()
        bus.subscribe(self._on_event)
        for subscriber in self.subscribers:
            bus.subscribe(subscriber)
        return bus

    def _wrap(self, devices: CellDevices) -> CellDevices:
        """The session's devices: the robot behind the STOP, the pedal shared with the panel."""
        self.pedal.pedal = devices.pedal
        self.pedal.clock = devices.clock
        robot = LatchedRobot(devices.robot, self.stop_latch)
        return replace(devices, robot=robot, pedal=self.pedal)

    def _begin(self) -> None:
        with self._lock:
            s = self._state
            s.failure, s.plan, s.path, s.entered = None, None, [], []
            s.marks, s.detections = (), None  # the holes of an earlier frame: gone
        self._last_position = None

    def _recording(self, path: Path, name: str, bus: EventBus):
        """A rerun record of the session on `bus` to `path` (a no-op where not recording)."""
        if not self.record:
            return contextlib.nullcontext()
        return self._cell().recorder(path, name, bus)

    def _teach_episode(self, again: int | None) -> None:
        """Record a new episode, or episode `again` once more."""
        recording = self.dataset.recording() if again is None else self.dataset.rerecording(again)
        with recording as take:
            self._teach(take.demonstration, self.dataset.folder / f"episode_{take.index:04d}.rrd")
        if again is not None and not take.replaced:
            self._say("warning", f"the new take did not finish: episode {again} stays as it was")

    def _teach(self, out: Path, record: Path) -> None:
        self._begin()
        bus = self._bus()
        try:
            with self._recording(record, f"teaching, {record.stem}", bus):
                self._cell().teach(self._wrap, out, bus)
        finally:
            self._refresh_truth()

    def _learn(self, take: Episode) -> None:
        skill = Skill.from_demonstration(
            take.demonstration(), source={"file": take.path.name, "episode": take.index}
        )
        name = take.path.with_suffix(".json").name
        skill.save(self.folder / "skills" / name)
        self._skill = name
        self._say(
            "info", f"learned {name} from {take.path.name} ({skill.source['duration_s']:.1f} s)"
        )

    def _look(self) -> None:
        frame = self._cell().look()
        detections = self.detector(frame)
        self._show(frame, detections, self._target)
        self._say("info", f"{len(detections.holes)} holes found; click one to choose it")

    def _assemble(self, runs: int) -> None:
        skill = Skill.load(self.folder / "skills" / str(self._skill))
        for _ in range(runs):
            if self.stop_latch.reason is not None or self._state.safety_stops:
                break
            self._begin()
            number = len(self._state.results) + 1
            folder = f"runs/run_{number:03d}"
            bus = self._bus()
            try:
                with self._recording(self.folder / folder / "run.rrd", f"run {number}", bus):
                    run = self._cell().assemble(
                        self._wrap, skill, self.detector, self._target, bus, self.settings
                    )
            finally:
                self._refresh_truth()
            write_run(self.folder / folder, run.outcome, run.record)
            error = run.localization_error
            row = RunRow(
                number,
                run.outcome.hole,
                None if error is None else 1e3 * error,
                run.outcome.success,
                run.outcome.message,
                folder,
            )
            with self._lock:
                self._state.results.append(row)

    def _refresh_truth(self) -> None:
        """After a job: the truth and the camera's image of the cell as it is now (where
        there is one; the twin has placed its next bar)."""
        cell = self._cell()
        truth, image = cell.truth(), cell.preview()
        with self._lock:
            self._state.truth = truth
        if image is not None:
            self._live(image)

    def _live(self, image: NDArray) -> None:
        with self._lock:
            self._state.image = image
            self._state.frame_number += 1

    # -- following the sessions (on the worker thread) -----------------------------------------

    def _on_event(self, event: Event) -> None:
        if isinstance(event, CycleSample):
            self._sample(event)
        elif isinstance(event, StepChanged):
            self.pedal.new_step()
            with self._lock:
                s = self._state
                s.session, s.step, s.prompt = event.session, event.step, event.prompt
                s.entered.append(event.step)
                if event.step == "failed":
                    s.failure = event.prompt
        elif isinstance(event, FrameCaptured):
            self._show(event.frame, event.detections, event.target)
        elif isinstance(event, PathPlanned):
            with self._lock:
                self._state.plan = event.positions
        elif isinstance(event, SafetyStop):
            with self._lock:
                self._state.safety_stops.append((self.now(), event.reason))
            self._say("error", f"safety stop: {event.reason}")
        elif isinstance(event, Message):
            self._say(event.level, event.text)
        elif isinstance(event, SessionEnded):
            self._say("info" if event.success else "error", f"{event.session}: {event.message}")

    def _sample(self, event: CycleSample) -> None:
        now, state = self.now(), event.state
        position = state.tool.position
        if self._last_position is not None and event.time > self._last_time:
            speed = float(np.linalg.norm(position - self._last_position)) / (
                event.time - self._last_time
            )
        else:
            speed = 0.0
        self._last_position, self._last_time = position.copy(), event.time
        if now - self._last_sample < 0.02:  # 50 Hz is plenty to draw
            return
        self._last_sample = now
        force = np.full(3, np.nan) if event.wrench is None else event.wrench.force
        links = None
        if now - self._last_link >= 0.1:
            self._last_link = now
            links = self._cell().link_positions(state.joints)
        with self._lock:
            s = self._state
            s.history.append((now, *force, float(np.linalg.norm(force)), speed))
            while s.history and s.history[0][0] < now - self.history:
                s.history.popleft()
            s.path.append(position.copy())
            if links is not None:
                s.links = links

    def _show(self, frame: RGBDFrame, detections: HoleDetections, target: int | None) -> None:
        with self._lock:
            self._state.image, self._state.detections = frame.color, detections
        self._mark(detections, target, frame)

    def _mark(
        self, detections: HoleDetections | None, target: int | None, frame: RGBDFrame | None = None
    ) -> None:
        """The holes as drawn on `frame` (None: the last one shown), the target marked."""
        if frame is not None:
            self._intrinsics = frame.intrinsics
        marks = []
        for hole in detections.holes if detections is not None else ():
            (u, v), radius = _pixel_circle(self._intrinsics, hole.T_camera_hole, hole.radius)
            marks.append(HoleMark(hole.index, u, v, radius, hole.confidence, hole.index == target))
        with self._lock:
            self._state.marks = tuple(marks)
            self._state.frame_number += 1

    def _on_press(self, time_: float, source: str) -> None:
        with self._lock:
            self._state.pedal_presses.append((self.now(), source))
            self._state.presses_taken += 1

    def _fail(self, message: str) -> None:
        with self._lock:
            self._state.failure = message
            self._state.step = "failed"
            self._state.prompt = f"The robot holds still. {message}"
        self._say("error", message)

    def _say(self, level: str, text: str) -> None:
        with self._lock:
            self._said += 1
            self._state.messages.append((self._said, f"{level}: {text}"))

    def _takes(self) -> list[str]:
        """The demonstrations' file names, in the order recorded."""
        return [e.path.name for e in self.dataset.episodes() if e.kind == "demonstration"]

    def _last_take(self) -> Episode | None:
        takes = [e for e in self.dataset.episodes() if e.kind == "demonstration"]
        return takes[-1] if takes else None

    def _skills(self) -> list[str]:
        return sorted(p.name for p in (self.folder / "skills").glob("*.json"))


def _pixel_circle(intrinsics, T_camera_hole: Pose, radius: float) -> tuple[NDArray, float]:
    """The centre (u, v) [px] of a hole's rim in the image and its radius [px]."""
    angles = np.linspace(0.0, 2.0 * np.pi, 16, endpoint=False)
    circle = np.stack(
        [radius * np.cos(angles), radius * np.sin(angles), np.zeros_like(angles)], axis=1
    )
    uv = intrinsics.project(T_camera_hole.transform(circle))
    centre = intrinsics.project(T_camera_hole.position)
    return centre, float(np.mean(np.linalg.norm(uv - centre, axis=1)))
