"""What every single-kind DMP holds (start, goal, forcing term, τ, dt), its rollouts and file."""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any, Generic, Self, TypeVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.dmp.forcing import ForcingTerm
from hrca.dmp.settings import DMPSettings
from hrca.dmp.timing import RolloutClock, rollout_clock
from hrca.jsonfile import JsonDocument
from hrca.validation import broadcast_batches, finite_array, positive_float, vector_batch

Trajectory = TypeVar("Trajectory")


class Primitive(JsonDocument, Generic[Trajectory]):
    """A DMP of one kind learned from one demonstration.

    Parameters
    ----------
    start, goal : ndarray, shape (k,)
        The demonstration's first and last sample.
    forcing : ForcingTerm
        The learned forcing term, weights (n_basis, n).
    tau : float
        The demonstration's duration [s].
    dt : float
        The demonstration's median sample step [s], the default output step.
    """

    def __init__(self, start: NDArray, goal: NDArray, forcing: ForcingTerm, tau: float, dt: float):
        self.start = np.ascontiguousarray(start, dtype=np.float64)
        self.goal = np.ascontiguousarray(goal, dtype=np.float64)
        self.forcing = forcing
        self.tau = tau
        self.dt = dt

    @property
    def settings(self) -> DMPSettings:
        """Gains and fit options."""
        return self.forcing.settings

    @classmethod
    def normalize(cls, endpoints: NDArray) -> NDArray:
        """Starts or goals (..., k) read from outside, as the DMP integrates them."""
        return endpoints

    @classmethod
    def stored_endpoint(cls, name: str, value: Any, size: int | None = None) -> NDArray:
        """A start or goal (k,) read from a file: finite, of `size` entries if given."""
        return finite_array(name, value, (size,))

    @classmethod
    def forcing_width(cls, endpoint_size: int) -> int:
        """Columns n of the forcing term for starts and goals of `endpoint_size`."""
        return endpoint_size

    def endpoints(
        self, starts: ArrayLike | None, goals: ArrayLike | None
    ) -> tuple[NDArray, NDArray]:
        """Starts and goals (B, k) for a batch of rollouts (None: the demonstration's)."""
        size = self.start.size
        starts, goals = broadcast_batches(
            starts=self.normalize(vector_batch("starts", starts, size, self.start)),
            goals=self.normalize(vector_batch("goals", goals, size, self.goal)),
        )
        return starts, goals

    def clock(self, duration: float | None, dt: float | None, until: float | None) -> RolloutClock:
        """The time base of a rollout (see `rollout`)."""
        return rollout_clock(self.tau, self.dt, duration, dt, until)

    def rollout(
        self,
        start: ArrayLike | None = None,
        goal: ArrayLike | None = None,
        duration: float | None = None,
        dt: float | None = None,
        until: float | None = None,
    ) -> Trajectory:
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
    ) -> Trajectory:
        """Like `rollout` for B movements at once: starts, goals (B, k), (k,) or None; a
        single one serves every movement. Returns a trajectory of arrays (B, N, ...)."""
        starts, goals = self.endpoints(starts, goals)
        clock = self.clock(duration, dt, until)
        forcing = self.forcing(clock.fine, clock.tau)
        return on_output_grid(self.integrate(starts, goals, clock.tau, clock.fine, forcing), clock)

    def integrate(
        self, starts: NDArray, goals: NDArray, tau: float, times: NDArray, forcing: NDArray
    ) -> Trajectory:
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
        start = cls.normalize(cls.stored_endpoint("start", document["start"]))
        goal = cls.normalize(cls.stored_endpoint("goal", document["goal"], start.size))
        shape = (settings.n_basis, cls.forcing_width(start.size))
        weights = finite_array("weights", document["weights"], shape)
        tau = positive_float("tau", document["tau"])
        dt = positive_float("dt", document["dt"])
        return cls(start, goal, ForcingTerm(weights, settings), tau, dt)


def first_of_batch(batch: Any) -> Any:
    """The first movement of a batched trajectory dataclass: every field but `times` loses
    its leading axis."""
    return replace(
        batch,
        **{f.name: getattr(batch, f.name)[0] for f in fields(batch) if f.name != "times"},
    )


def on_output_grid(batch: Any, clock: RolloutClock) -> Any:
    """A batched trajectory dataclass integrated on `clock.fine`, sampled at `clock.times`."""
    if clock.stride == 1:
        return batch
    return replace(
        batch,
        times=clock.times,
        **{
            f.name: getattr(batch, f.name)[:, :: clock.stride]
            for f in fields(batch)
            if f.name != "times"
        },
    )
