"""The collaborative assembly as an explicit state machine of the paper's steps, each begun
or ended by the worker's pedal:

1. WAIT_FOR_BAR: the worker places the bar in the stationary gripper → pedal;
2. LOCALIZE: one RGB-D frame, the holes found (fitted jointly to the bar's geometry by the
   cell's detectors), the target picked (given or at random) and located: as seen, or
   predicted from the bar where it is not seen or its estimate disagrees with the bar
   (`hrca.vision.bar_fit.locate_hole`);
3. INSERT: the skill rolled out from the tool's pose now to the hole and executed in
   stiffness mode, the rim's contact absorbed; success checked (depth reached, force within
   limits);
4. HOLD: the robot holds the bolt stiffly while the worker adds the second bar and tightens
   the nut → pedal;
5. RELEASE: the gripper lets go and the robot retracts along the hole's axis → DONE.

Every failure ends in FAILED with the robot holding still and a message that says why: no
hole found, the chosen hole not visible (nor predictable from the bar), the target not to be
trusted (the holes seen disagree with the bar's geometry), the goal out of reach, the force
limit during the insertion (the robot first backs off along the axis), a pedal timeout, a
stale or broken sensor reading, a hand in the insertion zone. The robot is commanded every
cycle while waiting, as a real-time link needs.

With a zone guard (`hrca.assembly.zone_guard.ZoneGuard`) the robot never moves with a hand
in the insertion zone: before each movement (the insertion, the search, the release, a back
off) the guard looks afresh, and on every cycle of it the guard's latest look counts; a hand
there stops the robot where it is, holding, and the run ends in FAILED (no back off: that
too would move). The worker starts again with a new run.
"""

from __future__ import annotations

import enum
import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.correction import CalibrationLearner
from hrca.assembly.goal_tracking import BarLostError, GoalTracker, TrackingSettings
from hrca.assembly.search import BROKEN, HoleSearch, SearchResult, SearchSettings
from hrca.assembly.skill import Skill, SkillPlan
from hrca.assembly.zone_guard import ZoneGuard
from hrca.control.admittance import SafetyLimits
from hrca.control.motion import straight_line
from hrca.devices import (
    ForceTorqueSensor,
    Gripper,
    RGBDCamera,
    RGBDFrame,
    Robot,
    RobotMode,
    RobotState,
    StepSignal,
    Wrench,
    stale,
)
from hrca.errors import HrcaError, UnreachablePoseError, UntrustedHoleError
from hrca.geometry import Pose, quat_rotate
from hrca.vision.bar_fit import locate_hole
from hrca.vision.detections import HoleDetections
from hrca.vision.pipeline import Detector

log = logging.getLogger(__name__)

#: Why the robot stopped when the guard saw a hand.
HAND_IN_ZONE = "a hand in the insertion zone: stopped, holding"


class Step(enum.Enum):
    """The task's steps, in order, and its two ends."""

    WAIT_FOR_BAR = "wait_for_bar"
    LOCALIZE = "localize"
    INSERT = "insert"
    HOLD = "hold"
    RELEASE = "release"
    DONE = "done"
    FAILED = "failed"


#: What the worker must do while each step runs.
PROMPTS = {
    Step.WAIT_FOR_BAR: "Place the bar in the stationary gripper, then press the pedal.",
    Step.LOCALIZE: "Hands off: the camera is looking for the holes.",
    Step.INSERT: "Keep clear: the robot inserts the bolt.",
    Step.HOLD: "Add the second bar and the nut, then press the pedal.",
    Step.RELEASE: "Keep clear: the robot lets go and withdraws.",
    Step.DONE: "Done: the assembly can be taken out.",
    Step.FAILED: "The robot holds still.",
}


class TaskObserver:
    """What a running task reports, as it happens.

    Every method does nothing unless overridden (`hrca.cell.assembly` turns them into events).
    """

    def step(self, step: Step, prompt: str) -> None:
        """The task entered `step`; `prompt` says what the worker must do."""

    def cycle(self, state: RobotState, command: Pose, wrench: Wrench | None) -> None:
        """One control cycle: what the robot measured, what was commanded, the F/T reading.

        Parameters
        ----------
        state : RobotState
            What the robot measured.
        command : Pose
            The tool pose commanded, T_base_tool.
        wrench : Wrench or None
            The F/T reading (sensor frame), where one was taken.
        """

    def frame(self, frame: RGBDFrame, detections: HoleDetections, target: int | None) -> None:
        """The camera's frame, the holes found in it and the target chosen (None: none)."""

    def planned(self, plan: SkillPlan, T_base_hole: Pose) -> None:
        """The movement of the insertion, planned from the skill to the hole at `T_base_hole`
        (where it was seen, corrected), before it starts."""

    def stopped(self, reason: str) -> None:
        """A safety stop: the robot backs off or holds because of `reason`."""


@dataclass(frozen=True)
class TaskSettings:
    """How the task runs (SI units).

    Parameters
    ----------
    pedal_timeout : float
        Longest wait for each pedal press [s].
    stiffness : tuple of float, (6,)
        The insertion's Cartesian stiffness, tool frame [N/m ×3, N·m/rad ×3].
    force_limit : float
        A quasi-static contact force (its magnitude since the start of the insertion, averaged
        over `force_window`) above it aborts the insertion [N].
    force_window : float
        The averaging time of `force_limit` [s]: the spike of an impact (a bolt's collar
        meeting the bar at approach speed) lasts a few cycles; a squeeze lasts.
    impact_limit : float
        A single reading above it aborts the insertion [N] (transient contact; ISO/TS 15066
        allows transients twice the quasi-static limit).
    back_off : float
        How far the tool then backs off along the hole's axis [m].
    success_depth : float
        How far below the opening the bolt's tip must end [m].
    success_lateral : float
        How far off the hole's axis (as localised, or as found by the search) the tip may end
        [m]: a tip that reached the depth this close can only be in the hole, since a bolt
        beside the bar is more than half its width off.
    duration : float or None
        The skill's duration [s] (None: the demonstration's).
    settle : float
        Hold at the goal before checking [s].
    min_confidence : float
        Detections below it are ignored.
    retract : float
        How far the tool withdraws along the hole's axis after release [m].
    workspace : tuple, (2, 3)
        The box the whole planned movement must stay in, lower and upper corner, base frame
        [m]: where the arm reaches with the bolt pointing down.
    search : SearchSettings, optional
        How to search for the hole when the bolt stops on the bar short of the depth (default:
        `SearchSettings()`, in position mode on the F/T sensor; None: no search, "not
        inserted" at once).
    tracking : TrackingSettings, optional
        How to follow a bar that moves during the approach (None: the hole is localised once,
        in LOCALIZE).
    verify_distance : float, optional
        After the insertion one more frame locates the target hole: farther than this from
        where it was when the bolt set off for it [m], the bar has moved and the insertion
        fails (a bolt pushed down where the bar no longer is reaches its depth too); None: no
        check.
    """

    pedal_timeout: float = 60.0
    stiffness: tuple[float, ...] = (600.0, 600.0, 800.0, 20.0, 20.0, 20.0)
    force_limit: float = 40.0
    force_window: float = 0.02
    impact_limit: float = 80.0
    back_off: float = 0.02
    success_depth: float = 0.010
    success_lateral: float = 0.003
    duration: float | None = None
    settle: float = 0.5
    min_confidence: float = 0.2
    retract: float = 0.06
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        SafetyLimits().workspace
    )
    search: SearchSettings | None = field(default_factory=SearchSettings)
    tracking: TrackingSettings | None = None
    verify_distance: float | None = 0.003


@dataclass(frozen=True)
class StepRecord:
    """One step as it ran.

    Parameters
    ----------
    step : str
        The step's name (`Step.value`).
    start, end : float
        When it began and ended, robot time [s] (end NaN while it runs).
    message : str
        What it said when it ended.
    """

    step: str
    start: float
    end: float
    message: str


@dataclass
class TaskOutcome:
    """How a run ended, with what it saw and did.

    Parameters
    ----------
    success : bool
        The bolt was inserted, held and released.
    step : Step
        The last step (DONE or FAILED).
    message : str
        Why it ended.
    hole : int or None
        The target hole's index.
    T_base_hole : Pose or None
        The target as localised (and corrected by the learner), base frame.
    detections : HoleDetections or None
        What the camera found.
    log : list of StepRecord
        The steps.
    times : numpy.ndarray, (N,)
        Robot time of each cycle of the insertion [s].
    commanded, measured : numpy.ndarray, (N, 3)
        Commanded and measured tool positions of the insertion, base frame [m].
    wrenches : numpy.ndarray, (N, 6)
        F/T readings of the insertion, sensor frame [N, N·m].
    hold_displacement : float or None
        How far the bolt moved while held [m].
    final_pose : Pose or None
        The tool's pose when the run ended, T_base_tool.
    search : SearchResult or None
        How the search for a missed hole went, where one ran.
    T_base_hole_seen : Pose or None
        The target as the camera saw it, before the learner's correction.
    tracker : GoalTracker or None
        How the goal followed the bar, where it did.
    verified : bool or None
        Whether the look after the insertion saw the target hole where the bolt went (None:
        not checked, or the frame could not locate it).
    """

    success: bool = False
    step: Step = Step.WAIT_FOR_BAR
    message: str = ""
    hole: int | None = None
    T_base_hole: Pose | None = None
    detections: HoleDetections | None = None
    log: list[StepRecord] = field(default_factory=list)
    times: NDArray = field(default_factory=lambda: np.zeros(0))
    commanded: NDArray = field(default_factory=lambda: np.zeros((0, 3)))
    measured: NDArray = field(default_factory=lambda: np.zeros((0, 3)))
    wrenches: NDArray = field(default_factory=lambda: np.zeros((0, 6)))
    hold_displacement: float | None = None
    final_pose: Pose | None = None
    search: SearchResult | None = None
    T_base_hole_seen: Pose | None = None
    tracker: GoalTracker | None = None
    verified: bool | None = None


class StepFailedError(HrcaError):
    """A step could not be done; the robot holds."""


class AssemblyTask:
    """The task on one cell: robot, wrist sensor, camera, pedal and (optionally) gripper.

    Parameters
    ----------
    robot : Robot
        The arm.
    sensor : ForceTorqueSensor
        The wrist F/T sensor.
    camera : RGBDCamera
        The camera that localises the holes.
    pedal : StepSignal
        The worker's pedal.
    detector : Detector
        Finds the holes in a camera frame.
    skill : Skill
        The insertion skill.
    gripper : Gripper, optional
        Lets go of the bolt in RELEASE (None: nothing to let go).
    settings : TaskSettings, optional
        How the task runs (default: `TaskSettings()`).
    observer : TaskObserver, optional
        Hears of every step, control cycle, camera frame and safety stop as it happens
        (default: no one).
    learner : CalibrationLearner, optional
        Kept across runs: corrects the holes the camera sees by what earlier searches found,
        and learns from this run's search (None: the camera is taken as it is).
    guard : ZoneGuard, optional
        Stops the robot when a hand is in the insertion zone (module docstring; None: the
        worker's pedal press is the only word that the zone is clear).
    """

    def __init__(
        self,
        robot: Robot,
        sensor: ForceTorqueSensor,
        camera: RGBDCamera,
        pedal: StepSignal,
        detector: Detector,
        skill: Skill,
        gripper: Gripper | None = None,
        settings: TaskSettings | None = None,
        observer: TaskObserver | None = None,
        learner: CalibrationLearner | None = None,
        guard: ZoneGuard | None = None,
    ) -> None:
        self.robot, self.sensor, self.camera, self.pedal = robot, sensor, camera, pedal
        self.guard = guard
        self.gripper = gripper
        self.detector = detector
        self.skill = skill
        self.settings = settings or TaskSettings()
        self.observer = observer or TaskObserver()
        self.learner = learner

    def run(self, hole: int | None = None, rng: np.random.Generator | None = None) -> TaskOutcome:
        """Run the task once, for hole `hole` (None: one of those found, drawn with `rng`).

        Returns
        -------
        TaskOutcome
            How it ended; a failure ends in FAILED with the robot holding, not in an error.
        """
        outcome = TaskOutcome()
        step = Step.WAIT_FOR_BAR
        try:
            self._enter(outcome, step)
            self._wait_for_pedal("the bar to be placed")
            self._close(outcome, "bar placed")

            step = Step.LOCALIZE
            self._enter(outcome, step)
            self._localize(outcome, hole, rng)

            step = Step.INSERT
            self._enter(outcome, step)
            self._insert(outcome)

            step = Step.HOLD
            self._enter(outcome, step)
            self._hold(outcome)

            step = Step.RELEASE
            self._enter(outcome, step)
            self._release(outcome)
            outcome.success = True
            outcome.step = Step.DONE
            outcome.message = f"hole {outcome.hole}: inserted, held and released"
            self.observer.step(Step.DONE, PROMPTS[Step.DONE])
        except HrcaError as error:  # StepFailedError and the devices' errors
            self.robot.hold()
            outcome.step = Step.FAILED
            outcome.message = f"{step.value}: {error}"
            self._close(outcome, f"failed: {error}")
            log.warning("assembly failed in %s: %s", step.value, error)
            self.observer.step(Step.FAILED, f"{PROMPTS[Step.FAILED]} {outcome.message}")
        outcome.final_pose = self.robot.state().tool
        return outcome

    # -- the steps ---------------------------------------------------------------------------

    def _localize(self, outcome: TaskOutcome, hole: int | None, rng) -> None:
        frame = self.camera.capture()
        detections = self.detector(frame)
        outcome.detections = detections
        found = {
            i: h
            for i, h in detections.by_index().items()
            if h.confidence >= self.settings.min_confidence and h.T_base_hole is not None
        }
        if not found:
            self.observer.frame(frame, detections, None)
            raise StepFailedError("no hole found in the camera's view")
        if hole is None:
            rng = rng or np.random.default_rng()
            hole = int(rng.choice(sorted(found)))
        elif not detections.numbered:
            self.observer.frame(frame, detections, None)
            raise StepFailedError(
                f"the holes seen could not be numbered, so hole {hole} is unknown"
            )
        try:
            seen, how = locate_hole(detections, hole, self.settings.min_confidence)
        except UntrustedHoleError as error:
            self.observer.frame(frame, detections, None)
            raise StepFailedError(str(error)) from error
        self.observer.frame(frame, detections, hole)
        outcome.hole = hole
        outcome.T_base_hole_seen = seen
        outcome.T_base_hole = outcome.T_base_hole_seen
        if self.learner is not None:
            outcome.T_base_hole = self.learner.apply(outcome.T_base_hole_seen)
        guess = "" if detections.numbered else " (the holes could not be numbered: a guess)"
        target = f"target hole {hole}{guess}" + ("" if how == "seen" else f", {how}")
        self._close(outcome, f"{len(found)} holes found; {target}")

    def _insert(self, outcome: TaskOutcome) -> None:
        s, robot = self.settings, self.robot
        T_base_hole = outcome.T_base_hole
        assert T_base_hole is not None
        plan = self.skill.plan(robot.state().tool, T_base_hole, robot.period, s.duration, s.settle)
        low, high = np.array(s.workspace)
        outside = np.any((plan.positions < low) | (plan.positions > high), axis=1)
        if outside.any():
            where = 1000 * plan.positions[int(np.argmax(outside))]
            raise StepFailedError(
                f"the goal is out of reach: the movement leaves the workspace box "
                f"{np.round(1000 * low).tolist()}–{np.round(1000 * high).tolist()} mm at "
                f"{np.round(where).tolist()} mm"
            )
        self.observer.planned(plan, T_base_hole)
        self._clear_to_move()
        robot.set_mode(RobotMode.STIFFNESS, np.asarray(s.stiffness))
        self.sensor.tare(20)  # forces below are contact forces (the tool's weight tared)
        times, commanded, measured, wrenches = [], [], [], []
        forces: list[float] = []
        window = max(1, round(s.force_window / robot.period))
        tracker = None
        if s.tracking is not None:
            tracker = GoalTracker(T_base_hole, robot.state().time, s.tracking)
            outcome.tracker = tracker
        next_look = robot.state().time + (s.tracking.interval if s.tracking else 0.0)
        try:
            ramp = 1.0 if s.tracking is None else robot.period / s.tracking.ramp_time
            for k in _progress(len(plan), tracker, ramp):
                if tracker is None:
                    pose = plan.pose(int(k))
                else:
                    now = robot.state().time
                    if now >= next_look:  # frozen too: the bar may move again
                        next_look = now + s.tracking.interval
                        tracker.see(self._look_again(outcome, tracker.goal), now)
                    T_base_hole = tracker.step(robot.period, robot.state().tool)
                    pose = plan.pose_at(k, T_base_hole)
                state = robot.command(pose)
                wrench = self.sensor.read()
                values = wrench.as_array()
                times.append(state.time)
                commanded.append(pose.position)
                measured.append(state.tool.position)
                wrenches.append(values)
                self._cycle(state, pose, wrench)
                if wrench.broken:
                    self.observer.stopped(BROKEN)
                    raise StepFailedError(BROKEN)
                old = stale(wrench, state.time)
                if old:  # no force limit can act on it: hold, no back-off
                    self.observer.stopped(old)
                    raise StepFailedError(old)
                forces.append(float(np.linalg.norm(values[:3])))
                over = force_over_limit(forces[-window:], s)
                if over:
                    self.observer.stopped(over)
                    self._back_off(T_base_hole, pose)
                    raise StepFailedError(
                        f"{over}; backed off {1e3 * s.back_off:.0f} mm along the hole's axis"
                    )
        except BarLostError as error:
            self.observer.stopped(str(error))
            raise StepFailedError(str(error)) from error
        except UnreachablePoseError as error:
            raise StepFailedError(f"the goal is out of reach: {error}") from error
        finally:
            outcome.times = np.array(times)
            outcome.commanded = np.array(commanded).reshape(-1, 3)
            outcome.measured = np.array(measured).reshape(-1, 3)
            outcome.wrenches = np.array(wrenches).reshape(-1, 6)
        if tracker is not None:
            outcome.T_base_hole = T_base_hole  # where the bar came to rest, as followed
        # Where the camera put the hole when the bolt set off for it, and the correction then.
        aimed = T_base_hole
        correction = None if self.learner is None else self.learner.correction().transform
        depth, lateral = _depth_and_lateral(robot.state().tool.position, T_base_hole)
        last = plan.pose_at(len(plan) - 1, T_base_hole)
        searched = ""
        if depth < s.success_depth and s.search is not None:
            self._clear_to_move()
            search = HoleSearch(robot, self.sensor, T_base_hole, s.search, self._cycle)
            result = search.run(-self.skill.T_hole_tool.position[2])
            outcome.search = result
            last = search.last_command or last
            if not result.found:
                self._back_off(T_base_hole, last)
                raise StepFailedError(
                    f"not inserted: tip {1e3 * depth:.1f} mm below the opening; the search "
                    f"found no hole: {result.reason}"
                )
            T_base_hole = result.T_base_hole  # the outcome keeps what the camera saw
            if self.learner is not None and outcome.T_base_hole_seen is not None:
                self.learner.observe(outcome.T_base_hole_seen, T_base_hole)
            depth, lateral = _depth_and_lateral(robot.state().tool.position, T_base_hole)
            searched = (
                f" after a {result.duration:.1f} s search (the hole was "
                f"{1e3 * result.distance:.2f} mm from where it was seen)"
            )
        if depth < s.success_depth or lateral > s.success_lateral:
            self._back_off(T_base_hole, last)
            raise StepFailedError(
                f"not inserted: tip {1e3 * depth:.1f} mm below the opening (need "
                f"{1e3 * s.success_depth:.0f}), {1e3 * lateral:.2f} mm off the axis{searched}"
            )
        checked = ""
        if s.verify_distance is not None:
            moved = self._moved_since(outcome, aimed, correction)
            outcome.verified = None if moved is None else moved <= s.verify_distance
            if outcome.verified is False:
                self._back_off(T_base_hole, last)
                raise StepFailedError(
                    f"the bar moved: the target hole is now {1e3 * moved:.1f} mm from where "
                    f"the bolt went (more than {1e3 * s.verify_distance:g} mm), so the bolt is "
                    "not in it"
                )
            checked = "" if moved is None else "; the camera sees the hole where the bolt is"
        self._close(
            outcome,
            f"inserted {1e3 * depth:.1f} mm, {1e3 * lateral:.2f} mm off axis{searched}{checked}",
        )

    def _look(self, outcome: TaskOutcome) -> HoleDetections:
        """One more frame during the run, its holes, reported with the target."""
        frame = self.camera.capture()
        detections = self.detector(frame)
        self.observer.frame(frame, detections, outcome.hole)
        return detections

    def _moved_since(
        self, outcome: TaskOutcome, aimed: Pose, correction: Pose | None
    ) -> float | None:
        """How far the target hole is, in a new frame, from `aimed` [m] (the frame corrected
        by the learner's `correction` when the bolt set off, as `aimed` was). Where the holes
        are numbered, now and when the target was chosen: the target located as in LOCALIZE
        (seen, or predicted from the bar while the bolt hides it); where they are not but the
        bar is fitted: the nearest place along the bar's centre line where a hole of some
        numbering would be. None where the frame cannot tell."""
        detections = self._look(outcome)

        def correct(pose: Pose) -> Pose:
            return pose if correction is None else correction @ pose

        first = outcome.detections
        if detections.numbered and first is not None and first.numbered:
            assert outcome.hole is not None  # a target numbered when it was chosen
            try:
                seen = locate_hole(detections, outcome.hole, self.settings.min_confidence)[0]
            except UntrustedHoleError:
                return None
            return float(correct(seen).distance(aimed)[0])
        bar = detections.bar
        if bar is None or not bar.consistent or bar.T_base_bar is None:
            return None
        n, spacing = bar.prior.n_holes, bar.prior.hole_spacing
        local = correct(bar.T_base_bar).inverse().transform(aimed.position)
        slot = np.clip(np.rint(local[0] / spacing + (n - 1) / 2), -(n - 1), 2 * (n - 1))
        return float(np.linalg.norm(local - [(slot - (n - 1) / 2) * spacing, 0.0, 0.0]))

    def _look_again(self, outcome: TaskOutcome, near: Pose) -> Pose | None:
        """The target hole in a new frame (corrected by the learner, as the first): where the
        holes are numbered, the one of its index as `locate_hole` trusts it (seen, or predicted
        from the bar), else the one nearest `near`; None if the camera finds none or the
        target cannot be trusted in this frame."""
        detections = self._look(outcome)
        holes = [
            h
            for h in detections.holes
            if h.confidence >= self.settings.min_confidence and h.T_base_hole is not None
        ]
        if not holes:
            return None
        if detections.numbered:
            assert outcome.hole is not None
            try:
                seen = locate_hole(detections, outcome.hole, self.settings.min_confidence)[0]
            except UntrustedHoleError:
                return None
        else:
            seen = min(holes, key=lambda h: h.T_base_hole.distance(near)[0]).T_base_hole
        return seen if self.learner is None else self.learner.apply(seen)

    def _hold(self, outcome: TaskOutcome) -> None:
        robot = self.robot
        robot.set_mode(RobotMode.POSITION)
        held = robot.hold().tool
        farthest = 0.0

        def watch() -> None:  # every cycle: the distance alone (as Pose.distance has it)
            nonlocal farthest
            moved = float(np.linalg.norm(held.position - robot.state().tool.position))
            farthest = max(farthest, moved)

        self._wait_for_pedal("the second bar and the nut", held, watch)
        outcome.hold_displacement = farthest
        self._close(outcome, f"held; the bolt moved {1e3 * farthest:.3f} mm at most")

    def _release(self, outcome: TaskOutcome) -> None:
        self._clear_to_move()
        if self.gripper is not None:
            self.gripper.release()
        assert outcome.T_base_hole is not None
        tool = self.robot.state().tool
        away = quat_rotate(outcome.T_base_hole.quaternion, [0.0, 0.0, self.settings.retract])
        self._follow(
            straight_line(
                tool, Pose(tool.position + away, tool.quaternion), 0.05, self.robot.period
            )
        )
        self._close(outcome, "released and retracted")

    # -- helpers -----------------------------------------------------------------------------

    def _wait_for_pedal(
        self, what: str, pose: Pose | None = None, every_cycle: Callable[[], None] | None = None
    ) -> None:
        """Hold `pose` (default: where the tool is) cycle by cycle until the pedal is pressed.

        Raises StepFailedError after the timeout.
        """
        robot = self.robot
        pose = pose or robot.hold().tool
        start = robot.state().time
        while self.pedal.poll() is None:
            state = robot.command(pose)
            self.observer.cycle(state, pose, None)
            if every_cycle is not None:
                every_cycle()
            if state.time - start > self.settings.pedal_timeout:
                raise StepFailedError(
                    f"no pedal press within {self.settings.pedal_timeout:.0f} s waiting for {what}"
                )

    def _back_off(self, T_base_hole: Pose, commanded: Pose) -> None:
        """Withdraw slowly along the hole's axis, from the last `commanded` pose.

        To `back_off` above where the tool is (in stiffness mode the two differ by the
        spring's stretch).
        """
        tool = self.robot.state().tool
        up = quat_rotate(T_base_hole.quaternion, [0.0, 0.0, self.settings.back_off])
        goal = Pose(tool.position + up, tool.quaternion)
        self._clear_to_move()
        try:
            self._follow(straight_line(commanded, goal, 0.02, self.robot.period))
        except UnreachablePoseError:
            log.warning("could not back off; holding where the tool is")

    def _follow(self, poses: list[Pose]) -> None:
        for pose in poses:
            self._cycle(self.robot.command(pose), pose, None)

    def _cycle(self, state: RobotState, command: Pose, wrench: Wrench | None) -> None:
        """A cycle of a movement: reported, then the guard's latest look (the cycle's pose
        told first, so that the guard knows where the tool is)."""
        self.observer.cycle(state, command, wrench)
        if self.guard is not None and self.guard.hand_in_zone():
            self._stop_for_hand()

    def _clear_to_move(self) -> None:
        """Before a movement: the guard looks afresh; a hand in the zone stops the run."""
        if self.guard is not None and self.guard.hand_in_zone(fresh=True):
            self._stop_for_hand()

    def _stop_for_hand(self) -> None:
        """Hold where the tool is and end the run: a hand is in the zone."""
        self.robot.hold()
        self.observer.stopped(HAND_IN_ZONE)
        raise StepFailedError(HAND_IN_ZONE)

    def _enter(self, outcome: TaskOutcome, step: Step) -> None:
        outcome.step = step
        outcome.log.append(StepRecord(step.value, self.robot.state().time, float("nan"), ""))
        log.info("assembly step: %s", step.value)
        self.observer.step(step, PROMPTS[step])

    def _close(self, outcome: TaskOutcome, message: str) -> None:
        last = outcome.log[-1]
        outcome.log[-1] = StepRecord(last.step, last.start, self.robot.state().time, message)


def _progress(n: int, tracker: GoalTracker | None, ramp: float) -> Iterator[float]:
    """The plan's sample index for each cycle: 0, 1, …, n − 1; while following a bar, the
    rate slowed to a pause, and back, by `ramp` per cycle as the tracker hovers or not."""
    if tracker is None:
        yield from range(n)
        return
    phase, rate = 0.0, 1.0
    while phase < n - 1:
        yield phase
        rate = min(1.0, max(0.0, rate + (-ramp if tracker.hovering else ramp)))
        phase = min(phase + rate, n - 1.0)
    yield float(n - 1)


def force_over_limit(forces: list[float], settings: TaskSettings) -> str | None:
    """Why the contact forces of the last `force_window` [N, newest last] abort the
    insertion, or None: their mean over the quasi-static limit, or the newest over the
    impact limit."""
    mean = sum(forces) / len(forces)
    if forces[-1] > settings.impact_limit:
        return (
            f"contact force {forces[-1]:.1f} N above the {settings.impact_limit:.0f} N impact limit"
        )
    if mean > settings.force_limit:
        return (
            f"contact force {mean:.1f} N (mean over {1e3 * settings.force_window:.0f} ms) above "
            f"the {settings.force_limit:.0f} N limit"
        )
    return None


def _depth_and_lateral(tip: NDArray, T_base_hole: Pose) -> tuple[float, float]:
    """How far [m] the tip (3,) is below the hole's opening along its axis, and off the axis."""
    local = T_base_hole.inverse().transform(tip)
    return float(-local[2]), float(np.hypot(local[0], local[1]))
