"""What every single-kind DMP holds, and its JSON file: start, goal, forcing term, τ, dt."""

from __future__ import annotations

import os
from dataclasses import fields, replace
from typing import Any, ClassVar, Self

from numpy.typing import ArrayLike, NDArray

from hrca.dmp.canonical import rollout_clock
from hrca.dmp.forcing import ForcingTerm
from hrca.dmp.settings import DMPSettings
from hrca.jsonfile import load_document, read_json, write_json
from hrca.validation import broadcast_batches, finite_array, positive_float, vector_batch


class Primitive:
    """A DMP of one kind learned from one demonstration.

    Parameters
    ----------
    start, goal : ndarray
        The demonstration's first and last sample.
    forcing : ForcingTerm
        The learned forcing term, weights (n_basis, n).
    tau : float
        The demonstration's duration [s].
    dt : float
        The demonstration's mean sample step [s], the default output step.
    """

    #: The ``format`` header of the JSON file (docs/file-formats.md) and its version.
    FORMAT: ClassVar[str]
    VERSION: ClassVar[int] = 1

    def __init__(self, start: NDArray, goal: NDArray, forcing: ForcingTerm, tau: float, dt: float):
        self.start = start
        self.goal = goal
        self.forcing = forcing
        self.tau = tau
        self.dt = dt

    @property
    def settings(self) -> DMPSettings:
        """Gains and fit options."""
        return self.forcing.settings

    @classmethod
    def normalise(cls, endpoints: NDArray) -> NDArray:
        """Starts or goals (..., k) as the DMP integrates them (here: unchanged)."""
        return endpoints

    @classmethod
    def forcing_width(cls, endpoint_size: int) -> int:
        """Columns n of the forcing term for start and goal of `endpoint_size`."""
        return endpoint_size

    def rollout(
        self,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> Any:
        """Generate the movement from start to goal, shaped like `self.start` (None: the
        demonstration's).

        duration [s] scales the movement in time (default: the demonstration's); dt [s] is
        the output step (default: the demonstration's); until [s] ≥ duration integrates past
        the end, to show the goal is held. The movement starts at rest. Returns a trajectory
        of arrays (N, ...).
        """
        return first_of_batch(self.rollout_batch(start, goal, duration, dt, until))

    def rollout_batch(
        self,
        starts: ArrayLike | None = None,
        goals: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> Any:
        """Like `rollout` for B movements at once: starts, goals (B, k), (k,) or None; a
        single one serves every movement. Returns a trajectory of arrays (B, N, ...)."""
        size = self.start.size
        starts, goals = broadcast_batches(
            starts=self.normalise(vector_batch("starts", starts, size, self.start)),
            goals=self.normalise(vector_batch("goals", goals, size, self.goal)),
        )
        tau, times = rollout_clock(self.tau, self.dt, duration, dt, until)
        return self.integrate(starts, goals, tau, times, self.forcing(times, tau))

    def integrate(
        self, starts: NDArray, goals: NDArray, tau: float, times: NDArray, forcing: NDArray
    ) -> Any:
        """Rollouts from starts (B, k) to goals (B, k) over tau [s] at times (N,) [s], with
        the forcing term f (N, n) at those times."""
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON form (docs/file-formats.md)."""
        return {
            "format": self.FORMAT,
            "version": self.VERSION,
            "settings": self.settings.to_dict(),
            "tau": self.tau,
            "dt": self.dt,
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "weights": self.forcing.weights.tolist(),
        }

    @classmethod
    def from_dict(cls, document: dict[str, Any]) -> Self:
        """Inverse of `to_dict`; raises InvalidInputError or KeyError on bad content."""
        settings = DMPSettings.from_dict(document["settings"])
        start = cls.normalise(finite_array("start", document["start"], (None,)))
        goal = cls.normalise(finite_array("goal", document["goal"], (start.size,)))
        shape = (settings.n_basis, cls.forcing_width(start.size))
        weights = finite_array("weights", document["weights"], shape)
        tau = positive_float("tau", document["tau"])
        dt = positive_float("dt", document["dt"])
        return cls(start, goal, ForcingTerm(weights, settings), tau, dt)

    def save(self, path: str | os.PathLike) -> None:
        """Write the DMP as a JSON file (atomic)."""
        write_json(path, self.to_dict())

    @classmethod
    def load(cls, path: str | os.PathLike) -> Self:
        """Read a DMP written by `save`; raises FileFormatError naming what is wrong."""
        return load_document(cls.from_dict, read_json(path, cls.FORMAT, {cls.VERSION}), path)


def first_of_batch(batch: Any) -> Any:
    """The first movement of a batched trajectory dataclass: every field but `times` loses
    its leading axis."""
    return replace(
        batch,
        **{f.name: getattr(batch, f.name)[0] for f in fields(batch) if f.name != "times"},
    )
