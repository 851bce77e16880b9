"""Following a bar that moves during the approach: the target hole is localised again at the
camera's rate, and the goal the skill's movement is carried by follows it through a low-pass
with rate limits, so that the commanded path stays smooth and slow enough; a bar that moves
faster than the robot may follow, or leaves the camera's view, stops the approach.

The skill's movement lives in the hole's frame (`SkillPlan.pose_at`): carrying it with the
filtered hole keeps the final approach along the hole's axis wherever the bar goes. Close to
the opening the approach waits for the bar to be still, and then the goal is frozen, so the
insertion aims at a still target.

All poses in the robot base frame; SI units.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrca.errors import HrcaError
from hrca.geometry import Pose, quat_exp, quat_log, quat_multiply
from hrca.validation import positive_float


class BarLostError(HrcaError):
    """The target hole left the camera's view, or moved faster than the robot may follow."""


@dataclass(frozen=True)
class TrackingSettings:
    """How the goal follows the bar.

    Parameters
    ----------
    interval : float
        Time between two localisations during the approach [s] (the camera's rate).
    time_constant : float
        Time constant of the goal's low-pass [s].
    max_goal_speed, max_goal_turn : float
        Fastest the filtered goal may move [m/s] and turn [rad/s]: added to the skill's own
        speed, the commanded tool stays within the KTC-level limits (0.25 m/s, 1 rad/s).
    max_goal_acceleration, max_goal_angular_acceleration : float
        Fastest the filtered goal's velocity [m/s²] and turn rate [rad/s²] may change: with
        the skill's own, the commanded tool's acceleration stays within the KTC's 2 m/s² every
        cycle, not only on average (a new look would otherwise change them in one cycle; a
        turn moves the tool, 0.1–0.3 m from the hole, with it).
    max_bar_speed : float
        A hole seen moving faster stops the approach [m/s].
    lost_time : float
        The hole unseen for longer stops the approach [s].
    freeze_distance : float
        Within this of the goal [m] the approach waits (`GoalTracker.hovering`: the movement
        pauses there, still following the bar) until the bar has been still for
        `still_time` and the goal has settled on it; then the goal freezes and the insertion
        aims at a still target.
    match_distance : float
        A detection farther than this from the goal is another hole [m].
    still_speed : float
        The bar counts as still while seen slower than this [m/s] (above the speed the
        detector's noise fakes between two looks).
    still_time : float
        How long the bar must have been still before the goal freezes [s].
    settled_distance : float
        How close the goal must be to the hole last seen before it freezes [m].
    moved_distance : float
        A frozen goal the hole is seen farther from than this [m] (the bar moved again,
        later looks keep watching): followed again while the bolt is above the opening; with
        the bolt in the hole, the approach stops.
    max_hover : float
        Longest wait for a bar that keeps moving [s]; then the approach stops.
    ramp_time : float
        Time over which the movement pauses, or resumes, near the bar [s].
    """

    interval: float = 0.1
    time_constant: float = 0.15
    max_goal_speed: float = 0.08
    max_goal_turn: float = 0.5
    max_goal_acceleration: float = 1.0
    max_goal_angular_acceleration: float = 2.0
    max_bar_speed: float = 0.2
    lost_time: float = 0.6
    freeze_distance: float = 0.03
    match_distance: float = 0.03
    still_speed: float = 0.01
    still_time: float = 0.3
    settled_distance: float = 0.0005
    moved_distance: float = 0.001
    max_hover: float = 10.0
    ramp_time: float = 0.2

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            positive_float(name, value)


class GoalTracker:
    """The filtered goal of one approach.

    Parameters
    ----------
    T_base_hole : Pose
        The target hole where it was first seen.
    time : float
        When [s].
    settings : TrackingSettings
    """

    def __init__(self, T_base_hole: Pose, time: float, settings: TrackingSettings) -> None:
        self.settings = settings
        self.goal = T_base_hole  # where the movement is carried now
        self.frozen = False
        #: Whether the approach is to wait: near the goal, the bar not yet still.
        self.hovering = False
        self._seen, self._seen_time = T_base_hole, time
        self._moved_time = time  # the last look that saw the bar move
        self._hovered = 0.0
        self._velocity = np.zeros(3)  # of the goal's origin [m/s]
        self._turn = np.zeros(3)  # the goal's rotation vector rate [rad/s]
        self.peak_bar_speed = 0.0

    def see(self, T_base_hole: Pose | None, time: float) -> None:
        """A localisation at `time` [s]: the hole, or None where it was not found.

        Raises
        ------
        BarLostError
            If the hole has been unseen for longer than `lost_time`, or was seen moving faster
            than `max_bar_speed`.
        """
        s = self.settings
        if T_base_hole is None or T_base_hole.distance(self._seen)[0] > s.match_distance:
            if self.frozen:
                return  # hidden by the tool over it: nothing to learn
            if time - self._seen_time > s.lost_time:
                raise BarLostError(
                    f"the target hole has not been seen for {time - self._seen_time:.2f} s "
                    "(out of the camera's view?): holding"
                )
            return
        speed = T_base_hole.distance(self._seen)[0] / max(time - self._seen_time, 1e-9)
        self.peak_bar_speed = max(self.peak_bar_speed, speed)
        if speed > s.max_bar_speed:
            raise BarLostError(
                f"the bar moves at {speed:.2f} m/s, faster than the {s.max_bar_speed:g} m/s the "
                "robot may follow: holding"
            )
        if speed > s.still_speed:
            self._moved_time = time
        self._seen, self._seen_time = T_base_hole, time

    @property
    def still(self) -> bool:
        """Whether the looks of the last `still_time` saw the bar still."""
        return self._seen_time - self._moved_time >= self.settings.still_time

    def step(self, dt: float, tool: Pose) -> Pose:
        """Move the goal towards the hole last seen over `dt` [s]; returns the goal. Near it
        (`tool`, the tool's pose now, within `freeze_distance`) the approach hovers until the
        bar is still and the goal settled on it, which freezes the goal.

        Raises
        ------
        BarLostError
            If the approach has hovered for longer than `max_hover`.
        """
        s = self.settings
        if self.frozen:
            drift = self.goal.distance(self._seen)[0]
            if drift <= s.moved_distance:
                return self.goal
            if self.goal.inverse().transform(tool.position)[2] <= 0.0:
                raise BarLostError(
                    f"the bar moved {1e3 * drift:.1f} mm with the bolt in its hole: holding"
                )
            self.frozen = False  # moved again before the bolt reached it: follow and wait
            self._velocity, self._turn = np.zeros(3), np.zeros(3)
            self._moved_time = self._seen_time
        self.hovering = tool.distance(self.goal)[0] < s.freeze_distance
        if self.hovering:
            if self.still and self.goal.distance(self._seen)[0] < s.settled_distance:
                self.frozen, self.hovering = True, False
                return self.goal
            self._hovered += dt
            if self._hovered > s.max_hover:
                raise BarLostError(
                    f"the bar has not come to rest within {s.max_hover:g} s of the robot "
                    "reaching it: holding"
                )
        blend = min(1.0, dt / s.time_constant)
        wanted = _clipped(blend * (self._seen.position - self.goal.position) / dt, s.max_goal_speed)
        self._velocity = self._velocity + _clipped(
            wanted - self._velocity, s.max_goal_acceleration * dt
        )
        shift = self._velocity * dt
        # Half rotation vector (quat_log's convention) from the goal to the hole seen.
        relative = quat_multiply(self._seen.quaternion, self.goal.inverse().quaternion)
        # Rotation vector rate (quat_log gives half the rotation vector), base frame [rad/s].
        wanted_turn = _clipped(2.0 * blend * quat_log(relative) / dt, s.max_goal_turn)
        self._turn = self._turn + _clipped(
            wanted_turn - self._turn, s.max_goal_angular_acceleration * dt
        )
        half = 0.5 * self._turn * dt
        self.goal = Pose(
            self.goal.position + shift, quat_multiply(quat_exp(half), self.goal.quaternion)
        )
        return self.goal


def _clipped(vector: np.ndarray, limit: float) -> np.ndarray:
    """`vector` (3,) scaled down to norm `limit` where longer."""
    norm = float(np.linalg.norm(vector))
    return vector if norm <= limit else vector * (limit / norm)
