"""A worker's forearm and hand in the twin: a few capsules on a mocap body that the camera sees
(colour and depth) and that touches nothing, so it never disturbs the robot, the bolt or the
bar.

`HandGeometry` gives the capsules (`hrca.sim.model.add_hand` puts them in the model, behind
`SimCell(..., hand=HandGeometry())`); `HandPath` is a timeline of minimum-jerk moves and
stays of the hand; `SimHand` poses the mocap body along a path every physics step, carries
the bar to the stationary gripper and sets it down exactly where the scene places it, and
says how far the hand is from a box (`clearance`: the ground truth of "a hand in the
insertion zone").

Frames: the hand frame has its origin at the centre of the palm, x along the hand towards the
fingertips, z out of the back of the hand; the forearm lies along −x. Poses in the base frame
(= MuJoCo's world frame), SI units, quaternions (w, x, y, z).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.errors import InvalidInputError
from hrca.geometry import (
    Pose,
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
    quat_rotate,
)
from hrca.profiles import minimum_jerk
from hrca.validation import finite_array

if TYPE_CHECKING:
    from hrca.sim.cell import SimCell

#: Name of the hand's mocap body in the cell's model (its geoms are HAND_NAME + "_...").
HAND_NAME = "hand"
#: Where the compiled model puts the hand until it is moved (base frame [m]): above the
#: table between the robot and the fixture, inside the cell's bounding box, so that the
#: model's extent (and with it the renderer's clipping planes) is the one without a hand.
HAND_PARKED = (0.30, 0.0, 0.20)
_NO_TURN = np.zeros(3)


@dataclass(frozen=True)
class HandGeometry:
    """The forearm and hand as capsules (hand frame: see the module docstring).

    Parameters
    ----------
    forearm_length, forearm_radius : float
        The forearm's capsule, from the wrist back along −x [m].
    palm_length, palm_width, palm_radius : float
        The palm: two capsules side by side along x, their axes `palm_width` apart [m].
    finger_length, finger_radius, finger_spacing : float
        The fingers: three capsules from the palm's front edge, `finger_spacing` apart,
        bent down by `finger_bend_deg` [m].
    finger_bend_deg : float
        How far the fingers point below the palm [deg].
    rgba : tuple of float, (4,)
        The skin's colour (RGBA, 0–1).
    """

    forearm_length: float = 0.25
    forearm_radius: float = 0.032
    palm_length: float = 0.06
    palm_width: float = 0.03
    palm_radius: float = 0.02
    finger_length: float = 0.075
    finger_radius: float = 0.009
    finger_spacing: float = 0.019
    finger_bend_deg: float = 15.0
    rgba: tuple[float, float, float, float] = (0.85, 0.64, 0.52, 1.0)

    def capsules(self) -> list[tuple[str, NDArray, NDArray, float]]:
        """The capsules: name, the two ends of the axis (3,) in the hand frame [m], radius [m].

        Returns
        -------
        list of (str, numpy.ndarray, numpy.ndarray, float)
            The forearm, the palm's two and the three fingers.
        """
        half_palm = self.palm_length / 2
        wrist = -half_palm - self.palm_radius
        bend = np.radians(self.finger_bend_deg)
        reach = self.finger_length * np.array([np.cos(bend), 0.0, -np.sin(bend)])
        capsules = [
            (
                f"{HAND_NAME}_forearm",
                np.array([wrist - self.forearm_length, 0.0, 0.0]),
                np.array([wrist, 0.0, 0.0]),
                self.forearm_radius,
            )
        ]
        for k, side in enumerate((-0.5, 0.5)):
            y = side * self.palm_width
            capsules.append(
                (
                    f"{HAND_NAME}_palm{k}",
                    np.array([-half_palm, y, 0.0]),
                    np.array([half_palm, y, 0.0]),
                    self.palm_radius,
                )
            )
        for k, side in enumerate((-1.0, 0.0, 1.0)):
            root = np.array([half_palm + self.palm_radius / 2, side * self.finger_spacing, 0.0])
            capsules.append((f"{HAND_NAME}_finger{k}", root, root + reach, self.finger_radius))
        return capsules


def segment_box_distance(a: ArrayLike, b: ArrayLike, low: ArrayLike, high: ArrayLike) -> float:
    """Exact distance from the segment a–b to an axis-aligned box [low, high].

    The squared distance along the segment is convex and piecewise quadratic in the segment's
    parameter, with knots where a coordinate crosses a face of the box: its minimum is at a
    knot or at the vertex of one piece.

    Parameters
    ----------
    a, b : array-like, (3,)
        The segment's ends [m].
    low, high : array-like, (3,)
        The box's corners [m], same frame.

    Returns
    -------
    float
        The distance [m] (0 where the segment touches or enters the box).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    d = b - a
    moving = d != 0.0
    cuts = np.concatenate(
        ((low - a)[moving] / d[moving], (high - a)[moving] / d[moving], [0.0, 1.0])
    )
    knots = np.unique(np.clip(cuts, 0.0, 1.0))
    mids = 0.5 * (knots[:-1] + knots[1:])
    points = a + mids[:, None] * d
    below, above = points < low, points > high
    face = np.where(below, low, high)
    active = below | above  # the coordinates outside the box in each piece
    numerator = -np.sum(np.where(active, (a - face) * d, 0.0), axis=1)
    denominator = np.sum(np.where(active, d * d, 0.0), axis=1)
    vertex = np.where(denominator > 0.0, numerator / np.maximum(denominator, 1e-300), mids)
    candidates = np.concatenate((knots, np.clip(vertex, knots[:-1], knots[1:])))
    points = a + candidates[:, None] * d
    gaps = points - np.clip(points, low, high)
    return float(np.sqrt(np.min(np.sum(gaps * gaps, axis=1))))


def pointing_pose(palm: ArrayLike, shoulder: ArrayLike, pitch_deg: float) -> Pose:
    """The hand at `palm`, pointing horizontally away from `shoulder` and tilted down.

    Parameters
    ----------
    palm, shoulder : array-like, (3,)
        The palm's centre and the worker's shoulder, base frame [m].
    pitch_deg : float
        How far the fingers point below the horizontal [deg].

    Returns
    -------
    Pose
        T_base_hand: x from the shoulder towards the palm (seen from above), then pitched
        down; the forearm reaches back towards the shoulder.
    """
    palm = finite_array("palm", palm, (3,))
    shoulder = finite_array("shoulder", shoulder, (3,))
    yaw = float(np.arctan2(palm[1] - shoulder[1], palm[0] - shoulder[0]))
    pitch = np.radians(pitch_deg)
    return Pose(palm, quat_multiply(quat_exp([0.0, 0.0, yaw / 2]), quat_exp([0.0, pitch / 2, 0.0])))


class HandPath:
    """The hand's poses over time: stays and minimum-jerk moves, one after the other.

    Parameters
    ----------
    start : Pose
        T_base_hand at `time`.
    time : float
        When the path starts [s] (simulated time).
    """

    def __init__(self, start: Pose, time: float = 0.0) -> None:
        self._starts: list[float] = [float(time)]
        # duration [s], start, goal, the turn from start to goal (rotation vector / 2, in
        # the start's frame)
        self._segments: list[tuple[float, Pose, Pose, NDArray]] = [(0.0, start, start, _NO_TURN)]

    @property
    def end(self) -> float:
        """When the last move or stay ends [s]."""
        return self._starts[-1] + self._segments[-1][0]

    @property
    def goal(self) -> Pose:
        """Where the path ends."""
        return self._segments[-1][2]

    def move(self, goal: Pose, duration: float) -> float:
        """Move from the end of the path to `goal` in `duration` [s] (minimum jerk).

        Returns
        -------
        float
            When the move ends [s].
        """
        if not duration > 0.0:
            raise InvalidInputError(f"a move's duration must be > 0 s, got {duration!r}")
        start = self.goal
        turn = quat_log(quat_multiply(quat_conjugate(start.quaternion), goal.quaternion))
        self._starts.append(self.end)
        self._segments.append((float(duration), start, goal, turn))
        return self.end

    def stay(self, duration: float) -> float:
        """Stay where the path ends for `duration` [s] (≥ 0); returns when the stay ends [s]."""
        if duration > 0.0:
            self._starts.append(self.end)
            self._segments.append((float(duration), self.goal, self.goal, _NO_TURN))
        return self.end

    def stay_until(self, time: float) -> float:
        """Stay where the path ends until `time` [s] (if later); returns the path's end [s]."""
        return self.stay(time - self.end)

    def segment(self, time: float) -> int:
        """The index of the move or stay under way at `time` [s] (0: before the path)."""
        return max(0, bisect.bisect_right(self._starts, time) - 1)

    def still(self, time: float) -> bool:
        """Whether the hand stays where it is at `time` [s] (a stay, or after the path)."""
        duration, start, goal, _ = self._segments[self.segment(time)]
        return start is goal or time >= self._starts[self.segment(time)] + duration

    def pose(self, time: float) -> Pose:
        """T_base_hand at `time` [s] (the start before the path, its goal after it)."""
        k = self.segment(time)
        duration, start, goal, turn = self._segments[k]
        if start is goal:
            return goal
        s, _ = minimum_jerk((time - self._starts[k]) / duration)
        position = start.position + s * (goal.position - start.position)
        quaternion = quat_multiply(start.quaternion, quat_exp(s * turn))
        return Pose.trusted(position, quaternion / np.linalg.norm(quaternion))


class SimHand:
    """The worker's hand in `cell` (built with `SimCell(..., hand=HandGeometry())`).

    `follow(path)` poses the hand along `path` after every physics step. `carry_bar` makes
    the bar move with the hand (the twin's bar is a static body: its pose in the model is
    moved, which the camera renders and the physics uses), `set_bar_down` puts it back
    exactly where the scene places it.

    Parameters
    ----------
    cell : SimCell
        The cell; its model must have the hand (`hrca.sim.model.add_hand`).

    Raises
    ------
    InvalidInputError
        If the cell's model has no hand.
    """

    def __init__(self, cell: SimCell) -> None:
        model = cell.model
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, HAND_NAME)
        if body < 0:
            raise InvalidInputError("the cell has no hand: build it with SimCell(..., hand=...)")
        self.cell = cell
        self._mocap = int(model.body_mocapid[body])
        geoms = np.flatnonzero(model.geom_bodyid == body)
        self._capsules = []  # axis ends (2, 3) in the hand frame [m], radius [m]
        for g in geoms:
            half = model.geom_size[g, 1] * quat_rotate(model.geom_quat[g], [0.0, 0.0, 1.0])
            ends = np.array([model.geom_pos[g] - half, model.geom_pos[g] + half])
            self._capsules.append((ends, float(model.geom_size[g, 0])))
        self._bar = model.body("bar").id
        self._bar_placed = (model.body_pos[self._bar].copy(), model.body_quat[self._bar].copy())
        self._T_hand_bar: Pose | None = None
        self._path: HandPath | None = None
        self._posed: int | None = None  # the path's stay the hand was last put at
        cell.on_step(self._update)

    @property
    def pose(self) -> Pose:
        """T_base_hand now."""
        data = self.cell.data
        return Pose(data.mocap_pos[self._mocap], data.mocap_quat[self._mocap])

    def move_to(self, T_base_hand: Pose) -> None:
        """Put the hand (and the bar it carries) at `T_base_hand` now."""
        data = self.cell.data
        data.mocap_pos[self._mocap] = T_base_hand.position
        data.mocap_quat[self._mocap] = T_base_hand.quaternion
        if self._T_hand_bar is not None:
            T_base_bar = T_base_hand @ self._T_hand_bar
            self.cell.model.body_pos[self._bar] = T_base_bar.position
            self.cell.model.body_quat[self._bar] = T_base_bar.quaternion

    def follow(self, path: HandPath) -> None:
        """Pose the hand along `path` from now on (after every physics step)."""
        self._path, self._posed = path, None
        self.move_to(path.pose(self.cell.time))

    def _update(self) -> None:
        path, now = self._path, self.cell.time
        if path is None:
            return
        if path.still(now):  # put there once per stay
            k = path.segment(now)
            if k == self._posed:
                return
            self._posed = k
        else:
            self._posed = None
        self.move_to(path.pose(now))

    @property
    def carrying(self) -> bool:
        """Whether the bar moves with the hand."""
        return self._T_hand_bar is not None

    def carry_bar(self, T_hand_bar: Pose) -> None:
        """Hold the bar at `T_hand_bar` (the bar frame in the hand frame) from now on."""
        self._T_hand_bar = T_hand_bar
        self.move_to(self.pose)

    def set_bar_down(self) -> None:
        """Let go of the bar: back exactly at its place in the stationary gripper."""
        self._T_hand_bar = None
        position, quaternion = self._bar_placed
        self.cell.model.body_pos[self._bar] = position
        self.cell.model.body_quat[self._bar] = quaternion

    def clearance(self, low: ArrayLike, high: ArrayLike, T_base_hand: Pose | None = None) -> float:
        """How far the hand is from the box [low, high] (base frame).

        Parameters
        ----------
        low, high : array-like, (3,)
            The box's corners, base frame [m].
        T_base_hand : Pose, optional
            Where the hand is (default: where it is now).

        Returns
        -------
        float
            The smallest distance of the hand's surface to the box [m]; ≤ 0 where the hand
            touches or is inside the box (then not a penetration depth).
        """
        T = T_base_hand or self.pose
        return min(
            segment_box_distance(*T.transform(ends), low, high) - radius
            for ends, radius in self._capsules
        )


def first_clear(
    hand: SimHand,
    path: HandPath,
    after: float,
    low: ArrayLike,
    high: ArrayLike,
    step: float = 0.01,
    resolution: float = 1e-4,
) -> float | None:
    """When the hand, along `path`, is first clear of the box [low, high] from `after` on.

    Scans the path every `step` [s], then bisects the crossing to `resolution` [s].

    Parameters
    ----------
    hand : SimHand
        The hand (its capsules).
    path : HandPath
        Its path.
    after : float
        From when [s].
    low, high : array-like, (3,)
        The box, base frame [m].
    step, resolution : float
        The scan's step and the crossing's precision [s].

    Returns
    -------
    float or None
        The first time [s] at or after `after` at which the hand's clearance is > 0; None if
        the path ends in the box.
    """
    clear = lambda t: hand.clearance(low, high, path.pose(t)) > 0.0  # noqa: E731
    if clear(after):
        return float(after)
    t = after
    while t <= path.end:
        t += step
        if clear(t):
            inside = t - step
            while t - inside > resolution:
                middle = 0.5 * (inside + t)
                inside, t = (inside, middle) if clear(middle) else (middle, t)
            return float(t)
    return None
