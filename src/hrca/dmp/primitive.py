"""What every single-kind DMP holds, and its JSON file: start, goal, forcing term, τ, dt."""

from __future__ import annotations

import os
from typing import Any, ClassVar, Self

from numpy.typing import ArrayLike, NDArray

from hrca.dmp.forcing import ForcingTerm
from hrca.dmp.settings import DMPSettings
from hrca.jsonfile import load_document, read_json, write_json
from hrca.validation import finite_array, positive_float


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
    def endpoint(cls, name: str, value: ArrayLike, size: int | None) -> NDArray:
        """A start or goal read from outside, checked (size None: any length)."""
        return finite_array(name, value, (size,))

    @classmethod
    def forcing_width(cls, endpoint_size: int) -> int:
        """Columns n of the forcing term for start and goal of `endpoint_size`."""
        return endpoint_size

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
        start = cls.endpoint("start", document["start"], None)
        goal = cls.endpoint("goal", document["goal"], start.size)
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
