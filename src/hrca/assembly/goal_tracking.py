"""Following a bar that moves during the approach: the target hole is localised again at the
camera's rate, and the goal the skill's movement is carried by follows it through a low-pass
with rate limits, so that the commanded path stays smooth and slow enough; a bar that moves
faster than the robot may follow, or leaves the camera's view, stops the approach.

The skill's movement lives in the hole's frame (`SkillPlan.pose_at`): carrying it with the
filtered hole keeps the final approach along the hole's axis wherever the bar goes. Close to
the opening the goal is frozen, so the insertion aims at a still target.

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
    max_bar_speed : float
        A hole seen moving faster stops the approach [m/s].
    lost_time : float
        The hole unseen for longer stops the approach [s].
    freeze_distance : float
        Within this of the goal the goal stops following [m]: the insertion aims at a still
        target.
    match_distance : float
        A detection farther than this from the goal is another hole [m].
    """

    interval: float = 0.1
    time_constant: float = 0.15
    max_goal_speed: float = 0.08
    max_goal_turn: float = 0.5
    max_bar_speed: float = 0.2
    lost_time: float = 0.6
    freeze_distance: float = 0.03
    match_distance: float = 0.03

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
        self._seen, self._seen_time = T_base_hole, time
        self._previous: tuple[Pose, float] | None = None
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
        self._seen, self._seen_time = T_base_hole, time

    def step(self, dt: float, tool: Pose) -> Pose:
        """Move the goal towards the hole last seen over `dt` [s] (unless `tool`, the tool's
        pose now, is within `freeze_distance` of the goal's end of the movement, which freezes
        it); returns the goal."""
        s = self.settings
        if self.frozen:
            return self.goal
        if tool.distance(self.goal)[0] < s.freeze_distance:
            self.frozen = True
            return self.goal
        blend = min(1.0, dt / s.time_constant)
        shift = blend * (self._seen.position - self.goal.position)
        norm = float(np.linalg.norm(shift))
        if norm > s.max_goal_speed * dt:
            shift *= s.max_goal_speed * dt / norm
        # Half rotation vector (quat_log's convention) from the goal to the hole seen.
        relative = quat_multiply(self._seen.quaternion, self.goal.inverse().quaternion)
        half = blend * quat_log(relative)
        angle = 2.0 * float(np.linalg.norm(half))
        if angle > s.max_goal_turn * dt:
            half *= s.max_goal_turn * dt / angle
        self.goal = Pose(
            self.goal.position + shift, quat_multiply(quat_exp(half), self.goal.quaternion)
        )
        return self.goal
