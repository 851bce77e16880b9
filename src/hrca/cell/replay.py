"""Safe replay of a tool path on any cell, real or twin: a recorded demonstration's measured
path with its timing, or a skill's plan to a given hole.

A `ReplaySession` takes a `ReplayPath` (`hrca.cell.replay_path`) and first checks the whole
movement before anything moves (each refusal a `ReplayRefusedError` naming the numbers): the
path and the lead-in stay in the workspace box, the robot is near the path's start, the path
at the chosen speed fraction stays within the speed limits. It then eases in from where the
robot is to the path's start on a straight line (`hrca.control.motion.straight_line`, at
most `ReplaySettings.ease_speed`), runs the path one `Robot.command` per control cycle (time
scaled by 1/speed fraction, resampled to the control period: position linear, orientation
slerp), and on request returns to where it started (backing off along the tool's axis first,
then a straight line). A pedal press, an external stop, a device error, a force beyond the
limits or an unusable F/T reading hold the robot at once and end the movement. Everything is
published on an `EventBus` like the other sessions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.skill import Skill
from hrca.cell.config import CellConfig
from hrca.cell.devices import CellDevices, build_devices
from hrca.cell.events import CycleSample, EventBus, SafetyStop, SessionEnded, StepChanged
from hrca.cell.replay_path import (
    ReplayPath,
    ReplayRefusedError,
    Source,
    in_workspace,
    source_path,
)
from hrca.control.admittance import SafetyLimits
from hrca.control.motion import straight_line
from hrca.devices import Clock, RobotMode, RobotState, SinglePresses, StepSignal, stale
from hrca.dmp.resampling import resample, resample_quaternions
from hrca.errors import HrcaError, InvalidInputError
from hrca.geometry import Pose, quat_angle, quat_rotate
from hrca.validation import float_in, positive_float
from hrca.vision.bar_fit import locate_hole
from hrca.vision.pipeline import Detector

SESSION = "replay"

#: The steps of a replay and what the worker is told in each.
PROMPTS = {
    "check": "Checking the movement before anything moves.",
    "ease_in": "Moving slowly to the start of the path; press the pedal to stop.",
    "replay": "Replaying; press the pedal to stop.",
    "return_home": "Returning to where the replay started; press the pedal to stop.",
    "done": "Done; the robot holds.",
    "stopped": "Stopped; the robot holds.",
    "refused": "Refused; nothing moved.",
}

#: After a stop on the real cell: how long a press that confirms the return home is waited
#: for [s], and what the worker is told.
HOME_CONFIRM_TIMEOUT = 60.0
CONFIRM_HOME = "Stopped; press the pedal to return to where the replay started."
#: A cycle longer than this many control periods advances the path by this many only.
MAX_LATE = 2.0
#: Closer than this [m, rad] the robot is at the path's start already (no lead-in).
AT_START = (1e-4, 1e-3)


@dataclass(frozen=True)
class ReplaySettings:
    """How a replay runs (SI units).

    Parameters
    ----------
    speed_fraction : float
        0 < f ≤ 1: the path's time is stretched by 1/f.
    limits : SafetyLimits
        The cell's limits: its workspace box, tool speed and angular speed caps for the
        commanded path, force and torque limits on the F/T reading, the oldest reading.
    ease_speed, ease_angular_speed : float
        Peak speeds of the lead-in and of the return home [m/s], [rad/s].
    max_start_distance, max_start_angle : float
        Farthest the robot may be from the path's start [m], [rad].
    retract : float
        How far the return home first backs off along the tool's axis (against the way the
        bolt points) before its straight line [m].
    stiffness : tuple of 6 float, optional
        Run the path (not the lead-in nor the return home: position mode) in the robot's
        stiffness mode with this tool-frame stiffness [N/m ×3, N·m/rad ×3]: contact then
        deflects the tool; None: position mode throughout.
    """

    speed_fraction: float = 1.0
    limits: SafetyLimits = field(default_factory=SafetyLimits)
    ease_speed: float = 0.05
    ease_angular_speed: float = 0.25
    max_start_distance: float = 0.3
    max_start_angle: float = math.radians(30.0)
    retract: float = 0.03
    stiffness: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        float_in("speed fraction", self.speed_fraction, 0.0, 1.0, low_open=True)
        positive_float("ease_speed", self.ease_speed)
        positive_float("ease_angular_speed", self.ease_angular_speed)
        if self.ease_speed > self.limits.speed:
            raise InvalidInputError(
                f"ease_speed {self.ease_speed} m/s is above the speed limit {self.limits.speed}"
            )
        if self.stiffness is not None and len(self.stiffness) != 6:
            raise InvalidInputError(f"stiffness needs 6 values, got {len(self.stiffness)}")


@dataclass
class ReplayOutcome:
    """How a replay went.

    Parameters
    ----------
    completed : bool
        The whole path ran (and, where asked, the return home).
    stopped : bool
        A stop ended it (pedal, external stop, device error, force).
    reason : str
        How it ended, in a sentence.
    tracking_error : float
        Largest distance between the commanded and the measured tool position, one cycle
        apart (the command of a cycle and the tool at its end), over the path [m].
    duration : float
        Robot time of the path's run [s] (without lead-in and return).
    peak_speed, peak_angular_speed : float
        Largest measured tool speed [m/s] and angular speed [rad/s] over the path.
    ease_peak_speed : float
        Largest measured tool speed of the lead-in [m/s] (0 without one).
    peak_force : float
        Largest F/T force magnitude read (tared at the start) [N].
    path_times : ndarray, shape (M,)
        The path time [s] commanded in each cycle of the run (to compare the measured tool
        with the path, time-aligned).
    commanded, measured : ndarray, shape (M, 3)
        Commanded and measured tool positions of each cycle of the run [m].
    times : ndarray, shape (M,)
        Robot time at the end of each cycle of the run [s].
    T_base_tool_start : Pose
        Where the robot was when the replay started.
    path : ReplayPath
        What was replayed.
    home_error : float or None
        Distance from the start pose after the return home [m] (None: no return).
    """

    completed: bool
    stopped: bool
    reason: str
    tracking_error: float
    duration: float
    peak_speed: float
    peak_angular_speed: float
    ease_peak_speed: float
    peak_force: float
    path_times: NDArray
    commanded: NDArray
    measured: NDArray
    times: NDArray
    T_base_tool_start: Pose
    path: ReplayPath
    home_error: float | None = None


def aligned_error(
    outcome: ReplayOutcome, max_lag: float = 0.06, step: float = 0.001
) -> tuple[float, float]:
    """How closely the replayed tool followed the path (`ReplayOutcome.path`): the largest
    distance [m] between the measured tool position of each cycle of the run and the path at
    the path time that cycle commanded less a constant lag, for the lag in [0, `max_lag`]
    (every `step` [s]) that fits best (a position servo follows its commands a few tens of
    ms late); and that lag [s]."""
    if outcome.measured.shape[0] == 0:
        return 0.0, 0.0
    path = outcome.path
    lags = np.arange(0.0, max_lag + step / 2, step)
    errors = [
        float(
            np.max(
                np.linalg.norm(
                    outcome.measured
                    - resample(path.times, path.positions, outcome.path_times - lag),
                    axis=1,
                )
            )
        )
        for lag in lags
    ]
    best = int(np.argmin(errors))
    return errors[best], float(lags[best])


class _StopError(Exception):
    """A stop during a movement: the robot already holds."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass
class _Trace:
    """What one movement did: per cycle the robot time, the path time, the command and the
    measured pose."""

    times: list[float] = field(default_factory=list)
    path_times: list[float] = field(default_factory=list)
    commanded: list[NDArray] = field(default_factory=list)
    measured: list[NDArray] = field(default_factory=list)
    quaternions: list[NDArray] = field(default_factory=list)

    def add(self, state: RobotState, command: Pose, path_time: float) -> None:
        """One cycle: its state at the end, what was commanded, at which path time [s]."""
        self.times.append(state.time)
        self.path_times.append(path_time)
        self.commanded.append(command.position)
        self.measured.append(state.tool.position)
        self.quaternions.append(state.tool.quaternion)

    def speeds(self) -> tuple[float, float]:
        """Peak measured speed [m/s] and angular speed [rad/s]."""
        if len(self.times) < 2:
            return 0.0, 0.0
        dt = np.diff(self.times)
        positions, quaternions = np.array(self.measured), np.array(self.quaternions)
        speed = np.linalg.norm(np.diff(positions, axis=0), axis=1) / dt
        turn = quat_angle(quaternions[1:], quaternions[:-1]) / dt
        return float(speed.max()), float(turn.max())


def _external_reason(stop: object) -> str | None:
    """Why `stop` (a StopLatch or an Event-like) says stop, or None."""
    if stop is None:
        return None
    if hasattr(stop, "reason"):
        reason = stop.reason
        return None if reason is None else f"STOP: {reason}"
    if stop.is_set():  # type: ignore[attr-defined]
        return "STOP: the external stop was set"
    return None


class ReplaySession:
    """One replay of `path` on `devices`.

    Parameters
    ----------
    devices : CellDevices
        Connected robot and F/T sensor; the pedal (if the cell has one) stops the replay.
    path : ReplayPath
        What to replay.
    settings : ReplaySettings, optional
    events : EventBus, optional
        Where to publish (a new bus by default); subscribe before `run`.
    stop : StopLatch or threading.Event, optional
        An external stop, checked every cycle.
    """

    def __init__(
        self,
        devices: CellDevices,
        path: ReplayPath,
        settings: ReplaySettings | None = None,
        events: EventBus | None = None,
        stop: object | None = None,
    ) -> None:
        self.devices, self.path = devices, path
        self.settings = settings or ReplaySettings()
        self.events = events or EventBus()
        self.stop = stop
        self.pedal: StepSignal | None = (
            None if devices.pedal is None else SinglePresses(devices.pedal, devices.clock)
        )
        self._peak_force = 0.0
        self._home: Pose | None = None
        #: How the last `run` went (None before one).
        self.outcome: ReplayOutcome | None = None

    # -- checks ------------------------------------------------------------------------

    def commands(self) -> tuple[NDArray, NDArray, NDArray]:
        """The run's commands at the nominal pace, one per control period: path times (M,)
        [s], positions (M, 3) [m] and quaternions (M, 4) (w, x, y, z), the path's time
        stretched by 1/f (what `check` checks the speeds of)."""
        step = self.settings.speed_fraction * self.devices.robot.period
        n = math.ceil(self.path.duration / step - 1e-9)
        at = np.minimum(np.arange(n + 1) * step, self.path.duration)
        return at, *self.poses_at(at)

    def poses_at(self, at: NDArray) -> tuple[NDArray, NDArray]:
        """The path at path times `at` (M,) [s]: positions (M, 3) [m] linearly interpolated,
        quaternions (M, 4) slerped (`hrca.dmp.resampling`), held past the ends."""
        path = self.path
        return resample(path.times, path.positions, at), resample_quaternions(
            path.times, path.quaternions, at
        )

    def check(self, T_base_tool: Pose) -> list[Pose]:
        """Check the whole movement from the robot at `T_base_tool`; returns the lead-in's
        poses (empty where the robot is at the start).

        Raises
        ------
        ReplayRefusedError
            If the robot is too far from the path's start, the lead-in or the path leaves the
            workspace box, or the path commands speeds beyond the limits at the speed
            fraction.
        """
        s, limits, period = self.settings, self.settings.limits, self.devices.robot.period
        start = self.path.start()
        distance, angle = T_base_tool.distance(start)
        if distance > s.max_start_distance or angle > s.max_start_angle:
            raise ReplayRefusedError(
                f"the robot is {1e3 * distance:.0f} mm and {math.degrees(angle):.1f}° from the "
                f"start of {self.path.source} (at most {1e3 * s.max_start_distance:.0f} mm and "
                f"{math.degrees(s.max_start_angle):.0f}°): move it nearer first"
            )
        in_workspace(self.path.positions, limits, f"{self.path.source}")
        lead: list[Pose] = []
        if distance > AT_START[0] or angle > AT_START[1]:
            lead = straight_line(T_base_tool, start, s.ease_speed, period, s.ease_angular_speed)
            in_workspace(np.array([p.position for p in lead]), limits, "the lead-in")
        at, positions, quaternions = self.commands()
        speed = np.linalg.norm(np.diff(positions, axis=0), axis=1) / period
        turn = quat_angle(quaternions[1:], quaternions[:-1]) / period
        f = s.speed_fraction
        for values, cap, units, name in (
            (speed, limits.speed, "m/s", "speed"),
            (turn, limits.angular_speed, "rad/s", "angular speed"),
        ):
            if values.size and values.max() > cap:
                k = int(np.argmax(values))
                raise ReplayRefusedError(
                    f"{self.path.source} at speed fraction {f:g} commands a tool {name} of "
                    f"{values[k]:.3f} {units} at t = {at[k]:.2f} s of the path, above the "
                    f"limit {cap:g} {units} (slow it down to at most "
                    f"{f * cap / values[k]:.2f})"
                )
        return lead

    # -- running -----------------------------------------------------------------------

    def run(self, return_home: bool = False) -> ReplayOutcome:
        """Check, ease in and replay the path; where `return_home` and the path ran to its
        end, return to where the robot was (`return_home`). The robot holds at the end; after
        a stop it holds where it stopped (`return_home` takes it back when asked).

        Raises
        ------
        ReplayRefusedError
            If a check fails (nothing has moved; the refusal is published too).
        HrcaError
            If the robot's mode cannot be set or the F/T sensor not tared (before anything
            moves; published too). Device errors once it moves end it as a stop instead.
        """
        robot, sensor = self.devices.robot, self.devices.sensor
        self._step("check")
        self._home = home = robot.state().tool
        try:
            lead = self.check(home)
        except ReplayRefusedError as error:
            self._step("refused")
            self._end(False, f"refused: {error}")
            raise
        stiffness = self.settings.stiffness
        try:
            robot.set_mode(RobotMode.POSITION)
            sensor.tare(20)  # forces below are contacts (and the tool's load, turned)
        except HrcaError as error:  # nothing has moved yet
            robot.hold()
            self._step("stopped")
            self._end(False, f"not started, the robot holds: {error}")
            raise
        ease, trace = _Trace(), _Trace()
        stopped, completed = False, False
        try:
            if lead:
                self._step("ease_in")
                self._follow(lead, ease)
            self._step("replay")
            if stiffness is not None:
                robot.set_mode(RobotMode.STIFFNESS, np.asarray(stiffness))
            self._run_path(trace)
            completed = True
            reason = f"replayed {self.path.source} ({self.path.duration:.2f} s of path)"
        except _StopError as stop:
            stopped, reason = True, stop.reason
        if stiffness is not None:
            robot.set_mode(RobotMode.POSITION)  # holds the measured pose stiffly
        robot.hold()
        self.outcome = self._outcome(completed, stopped, reason, ease, trace, home)
        if return_home and completed:
            return self.return_home()
        self._step("stopped" if stopped else "done")
        self._end(completed, reason)
        return self.outcome

    def return_home(self) -> ReplayOutcome:
        """After `run` (to its end or stopped): back to the pose where the replay started,
        first backing off `ReplaySettings.retract` along the tool's axis (out of a hole the
        path may end in), then on a straight line, both at the lead-in's speeds and checked
        against the workspace first; watched like the run (a stop holds the robot). Returns
        the run's outcome with `home_error` set, or with the stop or refusal in its reason
        (`completed` then False); publishes its end.

        Raises
        ------
        HrcaError
            If `run` has not run yet.
        """
        if self.outcome is None or self._home is None:
            raise HrcaError("return_home comes after run: nothing was replayed yet")
        outcome, home, robot = self.outcome, self._home, self.devices.robot
        try:
            self._return_home(home)
        except _StopError as stop:
            outcome.completed, outcome.stopped = False, True
            outcome.reason += f"; the return home stopped: {stop.reason}"
        except ReplayRefusedError as error:
            outcome.completed = False
            outcome.reason += f"; no return home: {error}"
        else:
            outcome.home_error = robot.state().tool.distance(home)[0]
            outcome.reason += f"; back where it started within {1e3 * outcome.home_error:.2f} mm"
        robot.hold()
        self._step("stopped" if outcome.stopped else "done")
        self._end(outcome.completed, outcome.reason)
        return outcome

    def _return_home(self, home: Pose) -> None:
        """Back off along the tool's axis, then a straight line to `home`."""
        s, robot = self.settings, self.devices.robot
        now = robot.state().tool
        axis = quat_rotate(now.quaternion, [0.0, 0.0, 1.0])
        backed = Pose(now.position - s.retract * axis, now.quaternion)
        period = robot.period
        back = straight_line(now, backed, s.ease_speed, period, s.ease_angular_speed)
        line = straight_line(backed, home, s.ease_speed, period, s.ease_angular_speed)
        poses = back + line
        in_workspace(np.array([p.position for p in poses]), s.limits, "the return home")
        self._step("return_home")
        self._follow(poses, _Trace())
        for _ in range(round(0.1 / period)):  # settle on the home pose, still watched
            self._cycle(home)

    def _follow(self, poses: list[Pose], trace: _Trace) -> None:
        """One command per cycle along `poses`, recording into `trace`."""
        for pose in poses:
            trace.add(self._cycle(pose), pose, float("nan"))

    def _run_path(self, trace: _Trace) -> None:
        """The path, paced by the robot's clock: each cycle commands the path at the time the
        cycle will end (the last cycle's length ahead, the path's time scaled by the speed
        fraction), a late cycle counting as at most `MAX_LATE` periods (the path then falls
        behind rather than jumping ahead); the last command is the path's end."""
        robot, f = self.devices.robot, self.settings.speed_fraction
        period, duration = robot.period, self.path.duration
        last, ahead = robot.state().time, period
        tau = 0.0
        while tau < duration:
            tau = min(duration, tau + f * ahead)
            positions, quaternions = self.poses_at(np.array([tau]))
            pose = Pose.trusted(positions[0], quaternions[0])
            state = self._cycle(pose)
            trace.add(state, pose, tau)
            ahead = min(max(state.time - last, 0.0), MAX_LATE * period)
            last = state.time

    def _cycle(self, pose: Pose) -> RobotState:
        """Command `pose` for one cycle, unless a stop came; read and check the F/T sensor.

        Raises
        ------
        _StopError
            After holding the robot, for a pedal press, an external stop, a device error, a
            force or torque beyond the limits, or an unusable F/T reading.
        """
        robot, sensor, limits = self.devices.robot, self.devices.sensor, self.settings.limits
        reason = _external_reason(self.stop)
        if reason is None and self.pedal is not None:
            try:
                press = self.pedal.poll()
            except HrcaError as error:
                reason = f"the pedal failed: {error}"
            else:
                if press is not None:
                    reason = f"the pedal was pressed at t = {press.time:.3f} s"
        if reason is not None:
            self._halt(reason)
        try:
            state = robot.command(pose)
            wrench = sensor.read()
        except HrcaError as error:
            self._halt(f"a device failed: {error}")
        self.events.publish(CycleSample(state.time, state, pose, wrench))
        if wrench.broken:
            self._halt("the F/T reading is broken (not finite, or at the sensor's range)")
        old = stale(wrench, state.time, limits.max_age)
        if old:
            self._halt(old)
        force, torque = float(np.linalg.norm(wrench.force)), float(np.linalg.norm(wrench.torque))
        self._peak_force = max(self._peak_force, force)
        if force > limits.force_limit:
            self._halt(f"force {force:.1f} N above the {limits.force_limit:g} N limit")
        if torque > limits.torque_limit:
            self._halt(f"torque {torque:.2f} N·m above the {limits.torque_limit:g} N·m limit")
        return state

    def _halt(self, reason: str) -> None:
        """Hold the robot now, publish the stop and end the movement."""
        robot = self.devices.robot
        try:
            state = robot.hold()
            time = state.time
        except HrcaError as error:  # the robot itself failed: say so, nothing more to do
            reason += f"; holding failed too: {error}"
            time = self.devices.clock.now()
        self.events.publish(SafetyStop(time, f"replay stopped, the robot holds: {reason}"))
        raise _StopError(reason)

    def _outcome(
        self,
        completed: bool,
        stopped: bool,
        reason: str,
        ease: _Trace,
        trace: _Trace,
        home: Pose,
    ) -> ReplayOutcome:
        commanded = np.array(trace.commanded).reshape(-1, 3)
        measured = np.array(trace.measured).reshape(-1, 3)
        error = np.linalg.norm(commanded - measured, axis=1)
        times = np.array(trace.times)
        peak_speed, peak_turn = trace.speeds()
        return ReplayOutcome(
            completed=completed,
            stopped=stopped,
            reason=reason,
            tracking_error=float(error.max()) if error.size else 0.0,
            duration=float(times[-1] - times[0]) if times.size > 1 else 0.0,
            peak_speed=peak_speed,
            peak_angular_speed=peak_turn,
            ease_peak_speed=ease.speeds()[0],
            peak_force=self._peak_force,
            path_times=np.array(trace.path_times),
            commanded=commanded,
            measured=measured,
            times=times,
            T_base_tool_start=home,
            path=self.path,
        )

    def _step(self, step: str) -> None:
        self.events.publish(StepChanged(self.devices.clock.now(), SESSION, step, PROMPTS[step]))

    def _end(self, success: bool, message: str) -> None:
        self.events.publish(SessionEnded(self.devices.clock.now(), SESSION, success, message))


def replay_on_cell(
    config: CellConfig,
    source: Source,
    settings: ReplaySettings | None = None,
    hole: int | None = None,
    detector: Detector | None = None,
    events: EventBus | None = None,
    stop: object | None = None,
    return_home: bool = False,
    allow_incomplete: bool = False,
    clock: Clock | None = None,
) -> ReplayOutcome:
    """Replay `source` on the cell of `config` (`ReplaySession`, with the cell file's safety
    limits unless `settings` says otherwise). A skill goes to hole `hole` as the camera
    finds it now (one frame through `detector`, `locate_hole`), with only the camera
    connected while the detector runs; a demonstration replays its recorded path. With
    `return_home` the robot goes back to where it started after the run; after a stop only
    once the pedal is pressed again (within `HOME_CONFIRM_TIMEOUT`; else it keeps holding).

    Raises
    ------
    HrcaError
        If a skill comes without a hole index, a camera or a detector, the hole is not found
        with confidence, a check refuses the replay (`ReplayRefusedError`), or a device cannot be
        connected.
    """
    settings = settings or ReplaySettings(limits=config.safety)
    devices = build_devices(config, clock)
    T_base_hole = None
    if isinstance(source, Skill):
        if hole is None or detector is None or devices.camera is None:
            raise HrcaError(
                "replaying a skill on the cell needs a hole index, a camera and a detector "
                "to find the hole"
            )
        with devices.camera:
            detections = detector(devices.camera.capture())
        T_base_hole = locate_hole(detections, hole)[0]
    with replace(devices, camera=None) as connected:
        robot = connected.robot
        path = source_path(source, robot.state().tool, robot.period, T_base_hole, allow_incomplete)
        session = ReplaySession(connected, path, settings, events, stop)
        outcome = session.run(return_home)
        if return_home and outcome.stopped and session.pedal is not None:
            session.events.publish(
                StepChanged(connected.clock.now(), SESSION, "confirm_home", CONFIRM_HOME)
            )
            if session.pedal.wait(HOME_CONFIRM_TIMEOUT) is not None:
                outcome = session.return_home()
        return outcome
