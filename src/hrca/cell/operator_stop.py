"""The operator's STOP between a session and the robot: latched from any thread (a panel's
button, a dropped connection), it holds the robot at its next cycle and ends the session
there, and keeps it holding, every later command refused, until it is reset."""

from __future__ import annotations

import threading

from hrca.devices import Robot, RobotProxy, RobotState
from hrca.errors import HrcaError
from hrca.geometry import Pose


class OperatorStopError(HrcaError):
    """The operator's STOP is latched: the robot holds and takes no command."""


class StopLatch:
    """The operator's STOP: latched from any thread, reset by the operator."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._reason: str | None = None

    @property
    def reason(self) -> str | None:
        """Why the STOP is latched, or None."""
        return self._reason

    def latch(self, reason: str) -> None:
        """Latch the STOP; the first reason stays until `reset`."""
        with self._lock:
            if self._reason is None:
                self._reason = reason

    def reset(self) -> None:
        """Release the latch."""
        with self._lock:
            self._reason = None


class LatchedRobot(RobotProxy):
    """`robot` behind a STOP latch.

    While latched, `command` holds the robot (its own `hold`: the twin's, the driver's) and
    raises `OperatorStopError` instead of moving; a session's own error handling then ends
    the run holding, as for any device error (an assembly's back-off moves through `command`
    too, so it cannot move either). Everything else passes through.

    Parameters
    ----------
    robot : Robot
        The cell's robot.
    stop : StopLatch
        The STOP it obeys (one for the operator station's life, whichever robot it guards).
    """

    def __init__(self, robot: Robot, stop: StopLatch) -> None:
        super().__init__(robot)
        self.stop = stop

    def command(self, T_base_tool: Pose) -> RobotState:
        """Command `T_base_tool`, or, with the STOP latched, hold and raise.

        Raises
        ------
        OperatorStopError
            While the STOP is latched (the robot then holds where it is).
        """
        reason = self.stop.reason
        if reason is not None:
            self.robot.hold()
            raise OperatorStopError(f"STOP: {reason}; the robot holds until the STOP is reset")
        return self.robot.command(T_base_tool)
