"""A simulated person's hand on the tool: the stand-in for the worker in every teaching run.

The person means to move the bolt along an intended path: reach from the start pose to
`approach_height` above the target hole with the bolt on the hole's axis, align there,
descend along the axis to `contact_height` above the opening, then insert slowly (as people
do just before contact) to `insert_depth`. Each segment follows a minimum-jerk profile whose
duration comes from its length and a comfortable speed. The point on that path
the person is aiming at now is the *intention* (a virtual trajectory, as in the
equilibrium-point account of reaching).

The hand is a spring-damper from the intention to the tool (translation, and a weaker one for
rotation, on the bolt's axis only: how the bolt is turned about itself does not matter): the
arm's intrinsic mechanical impedance, which acts on the tool at once. On top, what the
person decides reacts to the tool pose they saw `delay` earlier (reaction delay): the
intention only advances while that tool stays within `lag_distance` (and `lag_angle`) of it,
slowing from half of it; the *effort*, a voluntary push, grows with the seen lag (integral
action), and steadily (`push_rate`) while the seen tool is held back or does not move although
it is off the intention (stuck), so a robot that resists is pushed harder, up to `max_force`,
instead of the intention running away; the insertion only starts once the seen bolt is on the
hole axis within `align_position` and `align_angle`. The arm stiffens as it pushes
(co-contraction: the impedance grows with the effort, as human arm stiffness grows with the
force it exerts), which steadies a tool that sticks and slips. Physiological tremor
(`tremor_amplitude` at `tremor_frequency`, drawn with random phases and direction from the
rng) adds to the force, and the total force saturates at `max_force` (torque at
`max_torque`).

All poses and wrenches are in the robot base frame, SI units, quaternions (w, x, y, z).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hrca.errors import InvalidInputError
from hrca.geometry import (
    Pose,
    cross,
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
    quat_rotate,
    quat_slerp,
)
from hrca.profiles import minimum_jerk
from hrca.sim.cell import SimCell
from hrca.validation import positive_float

PHASES = ("reach", "align", "descend", "insert", "done")
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class TeacherParams:
    """How the simulated person moves and pushes (SI units; ranges are drawn per person).

    Parameters
    ----------
    approach_height, contact_height, insert_depth : float
        Bolt tip above the hole's opening when aligning and where the careful entry starts,
        and below the opening at the end [m].
    reach_speed, descend_speed, insert_speed : float
        Comfortable mean speeds that set each segment's duration [m/s].
    turn_speed : float
        Comfortable mean turn rate [rad/s].
    stiffness, damping : float
        The hand's translational impedance [N/m], [N·s/m].
    rotational_stiffness, rotational_damping : float
        The hand's rotational impedance [N·m/rad], [N·m·s/rad].
    effort_gain, rotational_effort_gain : float
        Growth rate of the voluntary push per unit of seen lag [N/(m·s)], [N·m/(rad·s)].
    push_rate, rotational_push_rate : float
        Growth rate of the push [N/s], [N·m/s] while the seen lag is at `lag_distance`
        (`lag_angle`), from half of it up; and while the seen tool is stuck: off the
        intention by more than `align_position` (`align_angle`) and moving slower than
        `stuck_speed` (`stuck_turn_speed`), at the full rate when still.
    stuck_speed, stuck_turn_speed : float
        Seen tool speeds below which the person feels the tool does not follow [m/s], [rad/s].
    cocontraction_force : float
        Effort [N] at which the hand's impedance has doubled: stiffness and rotational
        stiffness × (1 + |effort| / cocontraction_force), damping × its square root (the
        rotational effort counts as its force at a 0.1 m lever).
    relax_time : float
        Time constant [s] with which that push fades where it does not point at the
        intention (across the seen error, or back once the tool has passed it).
    max_force, max_torque : float
        Most comfortable push [N], [N·m]; the hand saturates there.
    lag_distance, lag_angle : float
        Largest seen lag at which the intention still advances [m], [rad].
    align_position, align_angle, align_dwell : float
        Tolerances (off the hole axis [m]; bolt axis to hole axis [rad]) to hold for
        `align_dwell` [s] before inserting.
    realign_position : float
        Seen tip farther than this off the axis [m] while still above the opening: the
        person goes back to the start of the slow entry and aligns again (lift and retry).
    done_tolerance : float
        Seen tip within this of the final point [m]: inserted.
    grip_height : float
        Where the hand holds the tool: this far from the TCP up the bolt's axis [m] (0: at
        the TCP). The hand's force acts there, so it also turns the tool about the TCP.
    delay : tuple of float, (2,)
        Reaction delay range (lo, hi) [s].
    tremor_amplitude, tremor_frequency : tuple of float, (2,)
        Tremor force amplitude [N] and frequency [Hz] ranges (lo, hi).
    """

    approach_height: float = 0.04
    contact_height: float = 0.003
    insert_depth: float = 0.015
    reach_speed: float = 0.12
    descend_speed: float = 0.015
    insert_speed: float = 0.004
    turn_speed: float = 0.5
    stiffness: float = 1000.0
    damping: float = 100.0
    rotational_stiffness: float = 10.0
    rotational_damping: float = 2.0
    effort_gain: float = 300.0
    rotational_effort_gain: float = 3.0
    push_rate: float = 30.0
    rotational_push_rate: float = 6.0
    stuck_speed: float = 0.002
    stuck_turn_speed: float = 0.02
    cocontraction_force: float = 25.0
    relax_time: float = 0.1
    max_force: float = 140.0
    max_torque: float = 15.0
    lag_distance: float = 0.01
    lag_angle: float = np.radians(10.0)
    align_position: float = 0.001
    align_angle: float = np.radians(2.0)
    align_dwell: float = 0.1
    realign_position: float = 0.0012
    done_tolerance: float = 0.003
    grip_height: float = 0.12
    delay: tuple[float, float] = (0.10, 0.15)
    tremor_amplitude: tuple[float, float] = (0.3, 1.0)
    tremor_frequency: tuple[float, float] = (8.0, 12.0)

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if isinstance(value, tuple):
                lo, hi = (positive_float(name, v) for v in value)
                if lo > hi:
                    raise InvalidInputError(f"{name} must be a range (lo ≤ hi), got {value}")
            elif name == "grip_height":
                if not 0.0 <= value < 1.0:  # NaN fails too
                    raise InvalidInputError(f"grip_height must be in [0, 1) m, got {value!r}")
            else:
                positive_float(name, value)


def _tilt(q_to: NDArray, q_from: NDArray) -> NDArray:
    """Rotation vector (3,) [rad], base frame, of the shortest turn of the bolt axis.

    From the bolt axis (tool z) of orientation q_from onto that of q_to; the turn about the
    bolt itself does not matter.
    """
    a = quat_rotate(q_from, _Z)
    b = quat_rotate(q_to, _Z)
    axis = cross(a, b)
    norm = float(np.linalg.norm(axis))
    if norm < 1e-12:
        return np.zeros(3)
    return axis * (float(np.arctan2(norm, a @ b)) / norm)


def _clamp_norm(vector: NDArray, limit: float) -> NDArray:
    norm = float(np.linalg.norm(vector))
    return vector * (limit / norm) if norm > limit else vector


class _Segment:
    """A minimum-jerk move of the intention from one pose to another in `duration` [s]."""

    def __init__(self, start: Pose, goal: Pose, speed: float, turn_speed: float) -> None:
        self.start, self.goal = start, goal
        distance, angle = start.distance(goal)
        self.duration = max(distance / speed, angle / turn_speed, 0.2)
        self._turn = 2.0 * quat_rotate(
            start.quaternion,
            quat_log(quat_multiply(quat_conjugate(start.quaternion), goal.quaternion)),
        )

    def at(self, t: float) -> tuple[Pose, NDArray, NDArray]:
        """Pose, velocity (3,) [m/s] and angular velocity (3,) [rad/s] at time t [s]."""
        s, ds = minimum_jerk(t / self.duration)
        rate = ds / self.duration if t < self.duration else 0.0
        position = self.start.position + s * (self.goal.position - self.start.position)
        quaternion = quat_slerp(self.start.quaternion, self.goal.quaternion, s)
        pose = Pose.trusted(position, quaternion / np.linalg.norm(quaternion))
        return pose, rate * (self.goal.position - self.start.position), rate * self._turn


class SimulatedTeacher:
    """A person's hand that moves the tool of `cell` from `start` into the hole.

    Parameters
    ----------
    cell : SimCell
        The cell; the hand pushes with `cell.push`.
    start : Pose
        T_base_tool the intended path starts from (usually the tool pose now).
    T_base_hole : Pose
        The target hole: origin at the centre of its opening, z out of the bar.
    rng : numpy.random.Generator
        Draws this person's reaction delay and tremor.
    params : TeacherParams, optional
        How the person moves and pushes.

    Attributes
    ----------
    phase : str
        One of `PHASES`.
    intention : Pose
        The pose the person aims at now, base frame.
    delay : float
        This person's reaction delay [s].
    tremor_frequency : float
        This person's tremor frequency [Hz].

    Notes
    -----
    Call `update()` once per control cycle (or `cell.on_step(teacher.update)`).
    """

    def __init__(
        self,
        cell: SimCell,
        start: Pose,
        T_base_hole: Pose,
        rng: np.random.Generator,
        params: TeacherParams | None = None,
    ) -> None:
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError(
                f"rng must be a numpy.random.Generator, got {type(rng).__name__}"
            )
        if not isinstance(start, Pose) or not isinstance(T_base_hole, Pose):
            raise InvalidInputError("start and T_base_hole must be Poses")
        self.cell = cell
        self.params = p = params or TeacherParams()
        self.T_base_hole = T_base_hole
        self.delay = float(rng.uniform(*p.delay))
        self.tremor_frequency = float(rng.uniform(*p.tremor_frequency))
        direction = rng.normal(size=3)
        self._tremor_amplitude = (
            rng.uniform(*p.tremor_amplitude) * direction / np.linalg.norm(direction)
        )
        self._tremor_phase = rng.uniform(0.0, 2.0 * np.pi, 3)

        axis = quat_rotate(T_base_hole.quaternion, [0.0, 0.0, 1.0])
        self._axis = axis
        q_goal = quat_multiply(
            _align(quat_rotate(start.quaternion, [0.0, 0.0, 1.0]), -axis), start.quaternion
        )
        above = Pose(T_base_hole.position + p.approach_height * axis, q_goal)
        entry = Pose(T_base_hole.position + p.contact_height * axis, q_goal)
        bottom = Pose(T_base_hole.position - p.insert_depth * axis, q_goal)
        self._segments = {
            "reach": _Segment(start, above, p.reach_speed, p.turn_speed),
            "descend": _Segment(above, entry, p.descend_speed, p.turn_speed),
            "insert": _Segment(entry, bottom, p.insert_speed, p.turn_speed),
        }
        self.phase = "reach"
        self._progress = 0.0  # time along the current segment [s]
        self._aligned_since: float | None = None
        self._after_align = "descend"
        self._last_time = cell.time
        self._times: list[float] = []
        self._seen: list[Pose] = []
        self._effort = np.zeros(6)
        self._wrench = np.zeros(6)
        self._seen_speed = np.zeros(2)  # seen tool speed [m/s] and turn rate [rad/s]
        self._last_seen: Pose | None = None
        self.intention, _, _ = self._segments["reach"].at(0.0)
        self._released = False

    @property
    def done(self) -> bool:
        """Inserted to depth and holding."""
        return self.phase == "done"

    def hand_force(self) -> NDArray:
        """Force (3,) [N] the hand applies at the TCP now, base frame."""
        return self._wrench[:3].copy()

    def hand_torque(self) -> NDArray:
        """Torque (3,) [N·m] the hand applies now, base frame."""
        return self._wrench[3:].copy()

    def release(self) -> None:
        """Let go of the tool (until the next `update`)."""
        self._wrench[:] = 0.0
        self.cell.push(np.zeros(3))

    def rest(self) -> None:
        """Keep the hands off the tool this cycle: no push, and the person's plan waits (the
        next `update` goes on from where it was)."""
        self.release()
        self._last_time = self.cell.time

    def tremor(self, time: float | NDArray) -> NDArray:
        """Tremor force (..., 3) [N], base frame, at `time` (...,) [s]."""
        phase = 2.0 * np.pi * self.tremor_frequency * np.asarray(time, dtype=float)[..., None]
        return self._tremor_amplitude * np.sin(phase + self._tremor_phase)

    def update(self) -> None:
        """Look (with delay), decide, and push: set `cell.push` for the coming steps."""
        p, cell = self.params, self.cell
        now = cell.time
        dt = max(0.0, now - self._last_time)
        self._last_time = now
        tool = cell.tool_pose()
        seen = self._see(now, tool)
        self._track_speed(seen, dt)

        # Where the person aims: advance the intention while the seen tool keeps up.
        seen_error = np.concatenate(
            (
                self.intention.position - seen.position,
                _tilt(self.intention.quaternion, seen.quaternion),
            )
        )
        lags = np.array(
            [
                np.linalg.norm(seen_error[:3]) / p.lag_distance,
                np.linalg.norm(seen_error[3:]) / p.lag_angle,
            ]
        )
        held_back = np.clip(2.0 * lags - 1.0, 0.0, 1.0)  # 0 below half the lag, 1 at it
        off = np.array(
            [lags[0] * p.lag_distance > p.align_position, lags[1] * p.lag_angle > p.align_angle]
        )
        stuck = off * np.clip(
            1.0 - self._seen_speed / (p.stuck_speed, p.stuck_turn_speed), 0.0, 1.0
        )
        gate = 1.0 - float(held_back.max())
        lateral, height, _ = self._axis_errors(seen)
        if self.phase in ("descend", "insert") and lateral > p.realign_position and height > 0:
            self.phase, self._after_align, self._progress = "align", "insert", 0.0
            self._aligned_since = None
            self.intention, _, _ = self._segments["insert"].at(0.0)
        if self.phase in self._segments:
            segment = self._segments[self.phase]
            self._progress = min(self._progress + gate * dt, segment.duration)
            self.intention, velocity, angular = segment.at(self._progress)
            velocity, angular = gate * velocity, gate * angular
            if self._progress >= segment.duration:
                self._advance_phase(now, seen)
        else:
            velocity = angular = np.zeros(3)
            self._advance_phase(now, seen)

        # Voluntary push: integral of the seen lag, and a steady build-up while held back;
        # it fades quickly once the seen tool has passed the intention.
        rates = (p.push_rate, p.rotational_push_rate)
        gains = (p.effort_gain, p.rotational_effort_gain)
        for k, part in enumerate((slice(0, 3), slice(3, 6))):
            error = seen_error[part]
            norm = float(np.linalg.norm(error))
            growth = gains[k] * error
            if norm > 0.0:
                growth = growth + rates[k] * max(held_back[k], stuck[k]) * error / norm
            effort = self._effort[part] + growth * dt
            if norm > 0.0:  # only the part along the seen error, and only towards it, lasts
                direction = error / norm
                along = max(0.0, float(effort @ direction)) * direction
                effort = along + (effort - along) * max(0.0, 1.0 - dt / p.relax_time)
            self._effort[part] = effort
        self._effort[:3] = _clamp_norm(self._effort[:3], p.max_force)
        self._effort[3:] = _clamp_norm(self._effort[3:], p.max_torque)

        # The hand's impedance on the tool it holds, now, stiffened by the effort.
        push = max(np.linalg.norm(self._effort[:3]), np.linalg.norm(self._effort[3:]) / 0.1)
        stiffening = 1.0 + push / p.cocontraction_force
        tool_velocity, tool_angular = cell.tool_velocity()
        force = (
            stiffening * p.stiffness * (self.intention.position - tool.position)
            + np.sqrt(stiffening) * p.damping * (velocity - tool_velocity)
            + self._effort[:3]
        )
        torque = (
            stiffening * p.rotational_stiffness * _tilt(self.intention.quaternion, tool.quaternion)
            + np.sqrt(stiffening) * p.rotational_damping * (angular - tool_angular)
            + self._effort[3:]
        )
        force = _clamp_norm(_clamp_norm(force, p.max_force) + self.tremor(now), p.max_force)
        self._wrench[:3] = force
        self._wrench[3:] = _clamp_norm(torque, p.max_torque)
        grip = quat_rotate(tool.quaternion, [0.0, 0.0, -p.grip_height])  # TCP → hand
        cell.push(self._wrench[:3], self._wrench[3:] + cross(grip, self._wrench[:3]))

    def _see(self, now: float, tool: Pose) -> Pose:
        """Record the tool pose and return the one seen `delay` ago (the oldest at first)."""
        self._times.append(now)
        self._seen.append(tool)
        i = bisect.bisect_right(self._times, now - self.delay) - 1
        if i > 0:  # forget what is older than needed
            del self._times[:i], self._seen[:i]
            i = 0
        return self._seen[max(i, 0)]

    def _track_speed(self, seen: Pose, dt: float) -> None:
        """Low-pass (0.1 s) the speed and turn rate of the tool the person sees."""
        if self._last_seen is not None and dt > 0.0:
            distance, angle = self._last_seen.distance(seen)
            blend = dt / (0.1 + dt)
            self._seen_speed += blend * (np.array([distance, angle]) / dt - self._seen_speed)
        self._last_seen = seen

    def _axis_errors(self, tool: Pose) -> tuple[float, float, float]:
        """The tip's distance off the hole axis, its height above the opening, its tilt.

        Distance and height [m], the bolt's tilt from the axis [rad].
        """
        offset = tool.position - self.T_base_hole.position
        height = float(offset @ self._axis)
        lateral = float(np.linalg.norm(offset - height * self._axis))
        tilt = _angle_between(quat_rotate(tool.quaternion, [0.0, 0.0, 1.0]), -self._axis)
        return lateral, height, tilt

    def _advance_phase(self, now: float, seen: Pose) -> None:
        p = self.params
        if self.phase == "reach":
            self.phase = "align"
        elif self.phase == "align":
            lateral, _, tilt = self._axis_errors(seen)
            if lateral <= p.align_position and tilt <= p.align_angle:
                if self._aligned_since is None:
                    self._aligned_since = now
                if now - self._aligned_since >= p.align_dwell:
                    self.phase, self._progress = self._after_align, 0.0
            else:
                self._aligned_since = None
        elif self.phase == "descend":
            self.phase, self._progress = "insert", 0.0
        elif self.phase == "insert":
            goal = self._segments["insert"].goal
            if np.linalg.norm(seen.position - goal.position) <= p.done_tolerance:
                self.phase = "done"


def _angle_between(a: NDArray, b: NDArray) -> float:
    """Angle [rad] between vectors a and b (3,)."""
    return float(np.arctan2(np.linalg.norm(cross(a, b)), a @ b))


def _align(a: NDArray, b: NDArray) -> NDArray:
    """The shortest rotation (4,) that turns direction a (3,) into direction b (3,)."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = cross(a, b)
    norm = float(np.linalg.norm(axis))
    angle = float(np.arctan2(norm, a @ b))
    if norm < 1e-12:
        if a @ b > 0.0:
            return np.array([1.0, 0.0, 0.0, 0.0])
        other = np.array([1.0, 0.0, 0.0]) if abs(a[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        axis = cross(a, other)
        norm = float(np.linalg.norm(axis))
    return quat_exp(0.5 * angle * axis / norm)
