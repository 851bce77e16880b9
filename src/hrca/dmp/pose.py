"""The 6-DoF pose DMP: a position DMP and a quaternion DMP on one canonical system."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.dmp.forcing import PathFit
from hrca.dmp.position import PositionDMP
from hrca.dmp.primitive import first_of_batch, on_output_grid
from hrca.dmp.quaternion import QuaternionDMP
from hrca.dmp.settings import DMPSettings, settings_from_options
from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.jsonfile import JsonDocument
from hrca.validation import finite_array

PoseBatch = Pose | Sequence[Pose] | ArrayLike | None


@dataclass(frozen=True, eq=False)
class PoseTrajectory:
    """A rollout in the base frame.

    times (N,) [s]; positions (N, 3) [m]; quaternions (N, 4) (w, x, y, z); velocities (N, 3)
    [m/s]; angular_velocities (N, 3) [rad/s]. Batched: a leading axis B on all but times.
    """

    times: NDArray
    positions: NDArray
    quaternions: NDArray
    velocities: NDArray
    angular_velocities: NDArray

    def pose(self, index: int) -> Pose:
        """The pose at sample `index` of an unbatched trajectory."""
        return Pose(self.positions[index], self.quaternions[index])


def pose_arrays(name: str, poses: PoseBatch) -> NDArray | None:
    """Poses as (B, 7) [x, y, z, qw, qx, qy, qz] from a Pose, a sequence of them, or (7,)/(B, 7)."""
    if poses is None:
        return None
    if isinstance(poses, Pose):
        return poses.as_array()[None, :]
    if isinstance(poses, Sequence) and any(isinstance(p, Pose) for p in poses):
        if not all(isinstance(p, Pose) for p in poses):
            raise InvalidInputError(f"{name} mixes Pose and other values; give Poses or an array")
        return np.stack([p.as_array() for p in poses])
    array = finite_array(name, poses)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != 7 or array.shape[0] == 0:
        raise InvalidInputError(
            f"{name} must be a Pose, a sequence of Pose, or an array (7,) or (B, 7) "
            f"[x, y, z, qw, qx, qy, qz], got shape {array.shape}"
        )
    return array


class PoseDMP(JsonDocument):
    """A 6-DoF movement primitive: where the tool goes and how it turns.

    Parameters
    ----------
    position : PositionDMP
        3-D position DMP [m].
    orientation : QuaternionDMP
        Orientation DMP; same duration τ and settings as the position DMP.
    """

    FORMAT = "hrca.dmp.pose"

    def __init__(self, position: PositionDMP, orientation: QuaternionDMP) -> None:
        if position.n_dims != 3:
            raise InvalidInputError(f"position DMP must be 3-D, got {position.n_dims}-D")
        if position.settings != orientation.settings:
            raise InvalidInputError("position and orientation DMPs must share their settings")
        if position.tau != orientation.tau or position.dt != orientation.dt:
            raise InvalidInputError(
                "position and orientation DMPs must share τ and dt, got "
                f"{position.tau}, {position.dt} and {orientation.tau}, {orientation.dt}"
            )
        self.position = position
        self.orientation = orientation

    @property
    def settings(self) -> DMPSettings:
        """Gains and fit options."""
        return self.position.settings

    @property
    def tau(self) -> float:
        """The demonstration's duration [s]."""
        return self.position.tau

    @property
    def dt(self) -> float:
        """The demonstration's median sample step [s], the default output step."""
        return self.position.dt

    @property
    def start(self) -> Pose:
        """The demonstration's first pose."""
        return Pose(self.position.start, self.orientation.start)

    @property
    def goal(self) -> Pose:
        """The demonstration's last pose."""
        return Pose(self.position.goal, self.orientation.goal)

    @classmethod
    def fit(
        cls,
        times: ArrayLike,
        positions: ArrayLike,
        quaternions: ArrayLike,
        n_basis: int = 50,
        **options: Any,
    ) -> PoseDMP:
        """Learn from one demonstration: times (T,) [s], positions (T, 3) [m], quaternions
        (T, 4) (w, x, y, z; signs may flip). Options are the fields of `DMPSettings`."""
        positions = finite_array("positions", positions)
        if positions.ndim != 2 or positions.shape[1] != 3:
            raise InvalidInputError(f"positions must have shape (T, 3), got {positions.shape}")
        fit = PathFit(times, settings_from_options(n_basis, options))
        return cls(PositionDMP.fit_path(fit, positions), QuaternionDMP.fit_path(fit, quaternions))

    def rollout(
        self,
        start: Pose | None = None,
        goal: Pose | None = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> PoseTrajectory:
        """Generate the movement from start to goal (None: the demonstration's).

        duration [s] scales the movement in time (default: the demonstration's); dt [s] is
        the output step (default: the demonstration's); until [s] ≥ duration integrates past
        the end, to show the goal is held. Starts at rest.
        """
        for name, value in (("start", start), ("goal", goal)):
            if value is not None and not isinstance(value, Pose):
                raise InvalidInputError(
                    f"{name} must be a Pose or None, got {type(value).__name__}"
                )
        return first_of_batch(self.rollout_batch(start, goal, duration, dt, until))

    def rollout_batch(
        self,
        starts: PoseBatch = None,
        goals: PoseBatch = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> PoseTrajectory:
        """B movements at once. starts, goals: a Pose, a sequence of B Poses, an array (7,) or
        (B, 7) [x, y, z, qw, qx, qy, qz], or None (the demonstration's); a single one is
        used for every movement. Returns arrays (B, N, ...)."""
        start_array, goal_array = pose_arrays("starts", starts), pose_arrays("goals", goals)
        position_starts, position_goals = self.position.endpoints(
            None if start_array is None else start_array[:, :3],
            None if goal_array is None else goal_array[:, :3],
        )
        rotation_starts, rotation_goals = self.orientation.endpoints(
            None if start_array is None else start_array[:, 3:],
            None if goal_array is None else goal_array[:, 3:],
        )
        clock = self.position.clock(duration, dt, until)
        features = self.position.forcing.features(clock.fine, clock.tau)
        translation = self.position.integrate(
            position_starts,
            position_goals,
            clock.tau,
            clock.fine,
            features @ self.position.forcing.weights,
        )
        rotation = self.orientation.integrate(
            rotation_starts,
            rotation_goals,
            clock.tau,
            clock.fine,
            features @ self.orientation.forcing.weights,
        )
        batch = PoseTrajectory(
            clock.fine,
            translation.positions,
            rotation.quaternions,
            translation.velocities,
            rotation.angular_velocities,
        )
        return on_output_grid(batch, clock)

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON form (docs/file-formats.md)."""
        return {
            "format": self.FORMAT,
            "version": self.VERSION,
            "position": self.position.to_dict(),
            "orientation": self.orientation.to_dict(),
        }

    @classmethod
    def from_dict(cls, document: dict[str, Any]) -> PoseDMP:
        """Inverse of `to_dict`; raises InvalidInputError or KeyError on bad content."""
        return cls(
            PositionDMP.from_dict(document["position"]),
            QuaternionDMP.from_dict(document["orientation"]),
        )
