"""The insertion skill learned from one demonstration: a pose DMP in the demonstrated hole's
frame and the tool's end pose relative to that hole, ``T_hole_tool``.

Learning the motion in the hole frame (the demonstration's tool poses ``T_hole_tool =
T_base_hole⁻¹ · T_base_tool``) makes the skill follow the bar: for a hole found at
``T_base_hole`` the goal is ``T_base_hole · T_hole_tool`` and the whole movement is carried by
that frame, so the final approach still runs along the hole's axis when the bar is turned
(a DMP learned in the base frame only moves its goal, and would approach a turned hole at the
demonstrated angle).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.activity import find_activity
from hrca.assembly.alignment import Path, mean_path
from hrca.dmp import PoseDMP
from hrca.errors import InvalidInputError
from hrca.files import refuse_same_file
from hrca.geometry import Pose, quat_multiply, quat_slerp
from hrca.jsonfile import JsonDocument
from hrca.recording import Demonstration
from hrca.validation import unit_quaternions

#: Largest RMS spread [m] of several demonstrations' end poses (hole frame) learned as one.
MAX_END_SPREAD = 0.005
#: Rest kept before the first and after the last moving sample [s].
REST_MARGIN = (0.1, 0.3)


@dataclass(frozen=True)
class SkillPlan:
    """A movement planned from a skill: tool poses in the base frame, and the goal.

    Parameters
    ----------
    times : numpy.ndarray, (N,)
        Times from the movement's start [s].
    positions : numpy.ndarray, (N, 3)
        Tool positions, base frame [m].
    quaternions : numpy.ndarray, (N, 4)
        Tool orientations, base frame (w, x, y, z).
    goal : Pose
        Where the tool ends, T_base_tool.
    in_hole : tuple of numpy.ndarray, optional
        The same movement in the hole's frame: positions (N, 3) [m] and quaternions (N, 4),
        T_hole_tool, to carry along with a hole that moves (`pose_at`).
    """

    times: NDArray
    positions: NDArray
    quaternions: NDArray
    goal: Pose
    in_hole: tuple[NDArray, NDArray] | None = None

    def __len__(self) -> int:
        return int(self.times.shape[0])

    def pose(self, index: int) -> Pose:
        """T_base_tool of sample `index`."""
        return Pose.trusted(self.positions[index], self.quaternions[index])

    def pose_at(self, index: float, T_base_hole: Pose) -> Pose:
        """T_base_tool at sample `index` (between two samples: interpolated, the position
        linearly, the orientation by slerp) for the hole at `T_base_hole` (where it is now)."""
        if self.in_hole is None:
            raise InvalidInputError("this plan was not made in a hole's frame")
        positions, quaternions = self.in_hole
        k = int(index)
        fraction = index - k
        if fraction == 0.0:
            return T_base_hole @ Pose.trusted(positions[k], quaternions[k])
        position = (1.0 - fraction) * positions[k] + fraction * positions[k + 1]
        quaternion = quat_slerp(quaternions[k], quaternions[k + 1], fraction)
        return T_base_hole @ Pose.trusted(position, quaternion)


class Skill(JsonDocument):
    """A pose DMP in the hole frame and the demonstrated end pose ``T_hole_tool``.

    Parameters
    ----------
    dmp : PoseDMP
        The movement of the tool in the demonstrated hole's frame.
    T_hole_tool : Pose
        The tool's pose at the end of the demonstration, in the hole's frame.
    source : dict
        Where it was learned from (file, robot, controller, duration), for the record.
    """

    FORMAT = "hrca.skill"
    #: Version 2 names the end pose `T_hole_tool` (version 1, still read, `T_hole_ee`).
    VERSION = 2
    READS = frozenset({1})

    def __init__(self, dmp: PoseDMP, T_hole_tool: Pose, source: dict[str, Any] | None = None):
        if not isinstance(dmp, PoseDMP) or not isinstance(T_hole_tool, Pose):
            raise InvalidInputError("a Skill needs a PoseDMP and a Pose T_hole_tool")
        self.dmp = dmp
        self.T_hole_tool = T_hole_tool
        self.source = dict(source or {})

    @classmethod
    def from_demonstration(
        cls,
        demo: Demonstration,
        n_basis: int = 60,
        source: dict[str, Any] | None = None,
        allow_incomplete: bool = False,
    ) -> Skill:
        """Learn from a demonstration file's content.

        Trims the rests at both ends and fits the motion in the frame of `demo.hole`.

        Parameters
        ----------
        demo : Demonstration
            The demonstration.
        n_basis : int
            Number of basis functions of the DMP.
        source : dict, optional
            Goes into the skill's record (with ``file``, the demonstration's path, which
            `save` then never writes over).
        allow_incomplete : bool
            Learn from a demonstration whose recording never finished.

        Raises
        ------
        InvalidInputError
            If the demonstration is incomplete (its recording never finished: ``complete``
            0) and not `allow_incomplete`, has no hole pose, or does not move.
        """
        source = dict(source or {})
        if not demo.complete and not allow_incomplete:
            _refuse_incomplete(demo, f" {source['file']}" if "file" in source else "")
        path = _in_hole_frame(demo)
        dmp = PoseDMP.fit(path.times, path.positions, path.quaternions, n_basis=n_basis)
        info = {
            "robot": demo.metadata.get("robot", ""),
            "controller": demo.metadata.get("controller", ""),
            "duration_s": float(path.times[-1]),
            "samples": int(path.times.size),
        }
        info.update(source)
        return cls(dmp, Pose(path.positions[-1], path.quaternions[-1]), info)

    @classmethod
    def from_demonstrations(
        cls,
        demos: Sequence[Demonstration],
        n_basis: int = 60,
        source: dict[str, Any] | None = None,
        allow_incomplete: bool = False,
        max_end_spread: float = MAX_END_SPREAD,
    ) -> Skill:
        """Learn one skill from several demonstrations of the same insertion: the DMP fitted
        to their time-aligned mean in the hole frame (`hrca.assembly.alignment.mean_path`);
        one demonstration is `from_demonstration`.

        The skill's ``source`` reports the spread: ``demonstrations`` (their number),
        ``durations_s``, ``spread_mm`` (mean and max RMS distance of the aligned
        demonstrations from the mean), ``spread_deg`` (the same for the orientation) and
        ``end_spread_mm``.

        Raises
        ------
        InvalidInputError
            If there are none, one is incomplete (and not `allow_incomplete`), has no hole or
            does not move, or their end poses in the hole frame spread by more than
            `max_end_spread` [m] (RMS): not demonstrations of the same insertion.
        """
        if len(demos) == 0:
            raise InvalidInputError("learning needs at least one demonstration, got none")
        if len(demos) == 1:
            return cls.from_demonstration(demos[0], n_basis, source, allow_incomplete)
        source = dict(source or {})
        for k, demo in enumerate(demos):
            if not demo.complete and not allow_incomplete:
                _refuse_incomplete(demo, f" {k}")
        mean = mean_path([_in_hole_frame(demo) for demo in demos])
        if mean.end_spread_m > max_end_spread:
            raise InvalidInputError(
                f"the demonstrations end {1e3 * mean.end_spread_m:.1f} mm apart (RMS, in the "
                f"hole frame), more than {1e3 * max_end_spread:.1f} mm: they are not "
                "demonstrations of the same insertion"
            )
        path = mean.path
        dmp = PoseDMP.fit(path.times, path.positions, path.quaternions, n_basis=n_basis)
        info = {
            "robot": demos[0].metadata.get("robot", ""),
            "controller": demos[0].metadata.get("controller", ""),
            "duration_s": float(path.times[-1]),
            "samples": int(path.times.size),
            "demonstrations": len(demos),
            "durations_s": [float(d) for d in mean.durations],
            "spread_mm": {
                "mean": 1e3 * float(mean.spread_m.mean()),
                "max": 1e3 * float(mean.spread_m.max()),
            },
            "spread_deg": {
                "mean": float(np.degrees(mean.spread_rad.mean())),
                "max": float(np.degrees(mean.spread_rad.max())),
            },
            "end_spread_mm": 1e3 * mean.end_spread_m,
        }
        info.update(source)
        return cls(dmp, Pose(path.positions[-1], path.quaternions[-1]), info)

    def save(self, path: str | os.PathLike) -> None:
        """Write the skill to `path` (atomic).

        Raises
        ------
        InvalidInputError
            If `path` is the demonstration it was learned from (``source["file"]``).
        """
        if "file" in self.source:
            refuse_same_file(path, self.source["file"], "the demonstration")
        super().save(path)

    def goal(self, T_base_hole: Pose) -> Pose:
        """Where the tool ends for a hole at `T_base_hole`: ``T_base_hole · T_hole_tool``."""
        return T_base_hole @ self.T_hole_tool

    def plan(
        self,
        T_base_tool: Pose,
        T_base_hole: Pose,
        dt: float,
        duration: float | None = None,
        settle: float = 0.5,
    ) -> SkillPlan:
        """The movement from the tool's pose now to the hole at `T_base_hole`.

        Parameters
        ----------
        T_base_tool : Pose
            The tool's pose now.
        T_base_hole : Pose
            The target hole.
        dt : float
            Time step [s].
        duration : float, optional
            Duration of the movement [s] (default: the demonstration's).
        settle : float
            Hold at the goal at the end [s].

        Returns
        -------
        SkillPlan
            Poses in the base frame.
        """
        T_hole_base = T_base_hole.inverse()
        start = T_hole_base @ T_base_tool
        tau = self.dmp.tau if duration is None else duration
        trajectory = self.dmp.rollout(start, self.T_hole_tool, duration, dt, tau + settle)
        positions = T_base_hole.transform(trajectory.positions)
        quaternions = quat_multiply(T_base_hole.quaternion, trajectory.quaternions)
        return SkillPlan(
            trajectory.times,
            positions,
            quaternions,
            self.goal(T_base_hole),
            (trajectory.positions, trajectory.quaternions),
        )

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON form (docs/file-formats.md)."""
        return {
            "format": self.FORMAT,
            "version": self.VERSION,
            "frame": "hole",
            "T_hole_tool": self.T_hole_tool.to_dict(),
            "source": self.source,
            "dmp": self.dmp.to_dict(),
        }

    @classmethod
    def from_dict(cls, document: dict[str, Any]) -> Skill:
        """Inverse of `to_dict`."""
        if document["frame"] != "hole":
            raise InvalidInputError(f"skill frame must be 'hole', got {document['frame']!r}")
        name = "T_hole_ee" if document.get("version") == 1 else "T_hole_tool"
        end = document[name]
        quaternion = unit_quaternions(f"{name}.quaternion_wxyz", end["quaternion_wxyz"])
        source = document.get("source", {})
        if not isinstance(source, dict):
            raise InvalidInputError(f"skill source must be a JSON object, got {source!r}")
        return cls(PoseDMP.from_dict(document["dmp"]), Pose(end["position"], quaternion), source)


def _moving_span(times: NDArray, positions: NDArray) -> slice:
    """The samples from `REST_MARGIN` before the first to after the last moving one (moving:
    faster than `SPEED_THRESHOLD`; `hrca.assembly.activity`)."""
    activity = find_activity(times, positions)
    first = np.searchsorted(times, activity.start - REST_MARGIN[0])
    last = np.searchsorted(times, activity.end + REST_MARGIN[1], side="right")
    return slice(int(first), int(last))


def _in_hole_frame(demo: Demonstration) -> Path:
    """The demonstration's moving span (`_moving_span`) as T_hole_tool, times from 0."""
    if demo.hole is None:
        raise InvalidInputError(
            "the demonstration has no hole pose (T_base_hole); record it with "
            "DemonstrationWriter(..., T_base_hole=...) or set_hole()"
        )
    keep = _moving_span(demo.times, demo.positions)
    T_hole_base = demo.hole.inverse()
    positions = T_hole_base.transform(demo.positions[keep])
    quaternions = quat_multiply(T_hole_base.quaternion, demo.quaternions[keep])
    return Path(demo.times[keep] - demo.times[keep][0], positions, quaternions)


def _refuse_incomplete(demo: Demonstration, name: str) -> None:
    seconds = float(demo.times[-1] - demo.times[0]) if len(demo) else 0.0
    raise InvalidInputError(
        f"the demonstration{name} is incomplete (complete = 0: its recording never "
        f"finished); it holds {len(demo)} samples, {seconds:.1f} s. Learn from it "
        "only on purpose: allow_incomplete=True (hrca learn --allow-incomplete)"
    )
