"""What a replay follows: a tool path in the base frame, checked before anything moves, made
from a recorded demonstration (its measured path with its timing), a skill's plan to a hole,
or what a file or an episode of a dataset holds (`resolve_source`)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.skill import Skill
from hrca.control.admittance import SafetyLimits
from hrca.episodes.reference import is_reference, resolve
from hrca.errors import FileFormatError, HrcaError, InvalidInputError
from hrca.geometry import Pose, quat_continuous
from hrca.recording import Demonstration, read_demonstration

#: Fewest samples, and shortest duration [s], of a path worth replaying.
MIN_SAMPLES, MIN_DURATION = 10, 0.05


class ReplayRefusedError(HrcaError):
    """The replay was refused before anything moved; the message says why, with the
    numbers."""


@dataclass(frozen=True)
class ReplayPath:
    """A tool path to replay, base frame.

    Parameters
    ----------
    times : ndarray, shape (N,)
        From the path's start [s], strictly increasing, times[0] = 0.
    positions : ndarray, shape (N, 3)
        T_base_tool positions [m].
    quaternions : ndarray, shape (N, 4)
        T_base_tool orientations (w, x, y, z), unit, signs made continuous.
    source : str
        What it is, in a few words (for messages).
    """

    times: NDArray
    positions: NDArray
    quaternions: NDArray
    source: str

    def __len__(self) -> int:
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        """[s]."""
        return float(self.times[-1])

    def start(self) -> Pose:
        """The first pose, T_base_tool."""
        return Pose(self.positions[0], self.quaternions[0])

    @classmethod
    def checked(
        cls, times: NDArray, positions: NDArray, quaternions: NDArray, source: str
    ) -> ReplayPath:
        """A path from raw samples, refused (`ReplayRefusedError`) if it has NaN or infinite
        values, too few samples (< `MIN_SAMPLES`), is too short (< `MIN_DURATION`), or its
        times do not increase."""
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        positions = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        quaternions = np.asarray(quaternions, dtype=np.float64).reshape(-1, 4)
        n = times.shape[0]
        if positions.shape[0] != n or quaternions.shape[0] != n:
            raise ReplayRefusedError(
                f"{source}: {n} times but {positions.shape[0]} positions and "
                f"{quaternions.shape[0]} quaternions"
            )
        named = (("times", times), ("positions", positions), ("quaternions", quaternions))
        for name, values in named:
            bad = ~np.all(np.isfinite(values.reshape(n, -1)), axis=1)
            if bad.any():
                raise ReplayRefusedError(
                    f"{source}: {int(bad.sum())} samples with NaN or infinite {name}, the first "
                    f"at sample {int(np.argmax(bad))}"
                )
        if n < MIN_SAMPLES:
            raise ReplayRefusedError(f"{source}: {n} samples, at least {MIN_SAMPLES} needed")
        steps = np.diff(times)
        if np.any(steps <= 0):
            k = int(np.argmax(steps <= 0))
            raise ReplayRefusedError(f"{source}: the times do not increase at sample {k + 1}")
        if times[-1] - times[0] < MIN_DURATION:
            raise ReplayRefusedError(
                f"{source}: {1e3 * (times[-1] - times[0]):.1f} ms long, at least "
                f"{1e3 * MIN_DURATION:.0f} ms needed"
            )
        norms = np.linalg.norm(quaternions, axis=1)
        if np.any(np.abs(norms - 1.0) > 1e-3):
            k = int(np.argmax(np.abs(norms - 1.0) > 1e-3))
            raise ReplayRefusedError(f"{source}: quaternion {k} has norm {norms[k]:.4f}, not 1")
        quaternions = quat_continuous(quaternions / norms[:, None])
        return cls(times - times[0], positions, quaternions, source)


def demonstration_path(
    demonstration: Demonstration, allow_incomplete: bool = False, name: str = "the demonstration"
) -> ReplayPath:
    """The measured tool path of `demonstration` with its timing (`ReplayPath.checked`);
    refused where the recording never finished (``complete`` False) unless
    `allow_incomplete`."""
    if not demonstration.complete and not allow_incomplete:
        raise ReplayRefusedError(
            f"{name} is incomplete (its recording never finished; {len(demonstration)} samples "
            "up to the last flush): replay it only on purpose (allow_incomplete)"
        )
    return ReplayPath.checked(
        demonstration.times, demonstration.positions, demonstration.quaternions, name
    )


def skill_path(
    skill: Skill, T_base_tool: Pose, T_base_hole: Pose, dt: float, name: str = "the skill"
) -> ReplayPath:
    """The skill's plan from `T_base_tool` (the tool now) to the hole at `T_base_hole`, every
    `dt` [s] (`Skill.plan`, with its settle at the goal)."""
    plan = skill.plan(T_base_tool, T_base_hole, dt)
    return ReplayPath.checked(plan.times, plan.positions, plan.quaternions, name)


def in_workspace(positions: NDArray, limits: SafetyLimits, what: str) -> None:
    """Refuse (`ReplayRefusedError`) positions (N, 3) [m] outside the workspace box, naming
    the first sample outside, where it is and the box."""
    low, high = np.array(limits.workspace)
    outside = np.any((positions < low) | (positions > high), axis=1)
    if outside.any():
        k = int(np.argmax(outside))
        raise ReplayRefusedError(
            f"{what} leaves the workspace: sample {k} of {len(positions)} is at "
            f"{_mm(positions[k], 1)} mm, outside the box {_mm(low)}–{_mm(high)} mm"
        )


def _mm(point: NDArray, decimals: int = 0) -> str:
    """A point [m] in mm, as [x, y, z]."""
    return "[" + ", ".join(f"{1e3 * v:.{decimals}f}" for v in point) + "]"


#: What `resolve_source` reads: a demonstration, or a skill.
Source = Demonstration | Skill

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def resolve_source(path: str | os.PathLike) -> Source:
    """What PATH names, told by its format (not its name): an HDF5 demonstration file
    (`read_demonstration`) or a skill's JSON document (`Skill.load`); or one episode of a
    dataset, ``DATASET:N`` (`hrca.episodes.reference`), as its trim keeps it.

    Raises
    ------
    FileNotFoundError
        If there is no such file.
    FileFormatError
        If it is neither, or damaged.
    """
    if is_reference(str(path)):
        _, chosen = resolve(str(path))
        if len(chosen) != 1:
            raise InvalidInputError(f"a replay takes one episode, {path} names {len(chosen)}")
        return chosen[0].demonstration()
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no demonstration or skill file at {path}")
    with path.open("rb") as f:
        head = f.read(len(_HDF5_SIGNATURE))
    if head == _HDF5_SIGNATURE:
        return read_demonstration(path)
    if head.lstrip()[:1] == b"{":
        return Skill.load(path)
    raise FileFormatError(
        f"{path} is neither a demonstration (HDF5) nor a skill (JSON): it begins with {head!r}"
    )


def source_path(
    source: Source,
    T_base_tool: Pose,
    dt: float,
    T_base_hole: Pose | None = None,
    allow_incomplete: bool = False,
    name: str | None = None,
) -> ReplayPath:
    """The path to replay from `source`: a demonstration's measured path
    (`demonstration_path`; `T_base_hole` must be None: it replays where it was recorded),
    or a skill's plan from the tool at `T_base_tool` to the hole at `T_base_hole`
    (`skill_path`, every `dt` [s]).

    Raises
    ------
    InvalidInputError
        If a skill comes without a hole, or a demonstration with one.
    ReplayRefusedError
        If the path is not fit to replay.
    """
    if isinstance(source, Skill):
        if T_base_hole is None:
            raise InvalidInputError("replaying a skill needs the hole to plan it to")
        return skill_path(source, T_base_tool, T_base_hole, dt, name or "the skill")
    if T_base_hole is not None:
        raise InvalidInputError(
            "a demonstration replays the path it recorded; a hole applies to a skill only"
        )
    return demonstration_path(source, allow_incomplete, name or "the demonstration")
