"""A guard of the insertion zone: whether a person's hand is where the robot works, so that
the task never moves the robot with a hand there (`AssemblyTask(..., guard=...)`)."""

from __future__ import annotations

from abc import ABC, abstractmethod


class ZoneGuard(ABC):
    """Says whether a hand is in the insertion zone (the robot's own tool is not a hand)."""

    @abstractmethod
    def hand_in_zone(self, fresh: bool = False) -> bool:
        """Whether a hand is in the zone now.

        Parameters
        ----------
        fresh : bool
            Look now (True), or answer from a look no older than the guard's own rate.

        Returns
        -------
        bool
        """
