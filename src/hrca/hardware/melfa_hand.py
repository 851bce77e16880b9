"""The robot hand of a MELFA arm as a `Gripper`, driven through the I/O fields of the running
Mxt link (`MelfaRobot.request_io`), so no second connection to the controller is needed.

A double-solenoid hand has one output to open and one to close (on MELFA controllers the hand
outputs are general outputs from 900, e.g. 900/901 for hand 1, as the HANDTYPE parameter
sets), and check inputs that say it is open or closed. `grip` sets the close output and
clears the open one (`release` the opposite) in one command, then reads the check inputs
every cycle until they report the new state or `timeout` passes (DeviceError). While it
waits it keeps the real-time link alive by commanding the pose the robot measured when the
call began: the arm holds still.
"""

from __future__ import annotations

from dataclasses import dataclass

from hrca.devices import Clock, Gripper
from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose
from hrca.hardware.melfa import MelfaRobot
from hrca.hardware.mxt import IoType
from hrca.hardware.mxt_link import IoReading, IoRequest
from hrca.validation import positive_float

#: Signals one Mxt I/O request covers, from its first signal.
_SPAN = 16


@dataclass(frozen=True)
class HandSignals:
    """Signal numbers of the hand: `open_output` and `close_output` (general outputs, within
    16 of each other), the check inputs `opened_input` and `closed_input` (general inputs,
    within 16 of each other; None where the hand has no such check, at least one), and how
    long opening or closing may take [s]."""

    open_output: int = 900
    close_output: int = 901
    opened_input: int | None = 900
    closed_input: int | None = 901
    timeout: float = 2.0

    def __post_init__(self) -> None:
        signals = {"open_output": self.open_output, "close_output": self.close_output}
        signals |= {"opened_input": self.opened_input, "closed_input": self.closed_input}
        for name, value in signals.items():
            if value is None and name.endswith("input"):
                continue
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 65536:
                raise InvalidInputError(f"{name} must be a signal number 0…65535, got {value!r}")
        if self.open_output == self.close_output:
            raise InvalidInputError(f"open and close outputs must differ, got {self.open_output}")
        if abs(self.open_output - self.close_output) >= _SPAN:
            raise InvalidInputError(
                f"open and close outputs must be within {_SPAN} signals of each other (one "
                f"Mxt request), got {self.open_output} and {self.close_output}"
            )
        inputs = self.inputs
        if not inputs:
            raise InvalidInputError("the hand needs an opened or a closed check input")
        if max(inputs) - min(inputs) >= _SPAN:
            raise InvalidInputError(
                f"check inputs must be within {_SPAN} signals of each other, got {inputs}"
            )
        positive_float("timeout", self.timeout)

    @property
    def inputs(self) -> list[int]:
        """The configured check inputs."""
        return [n for n in (self.opened_input, self.closed_input) if n is not None]

    def reports(self, reading: IoReading, closed: bool) -> bool:
        """Whether the check inputs in `reading` say the hand is closed (or open)."""
        if reading.kind is not IoType.IN:
            return False
        wanted = {self.closed_input: closed, self.opened_input: not closed}
        return all(reading.bit(n) is state for n, state in wanted.items() if n is not None)


class MelfaGripper(Gripper):
    """The hand on a `MelfaRobot`.

    Parameters
    ----------
    robot : MelfaRobot
        The arm whose Mxt link carries the hand's signals; connect it first.
    signals : HandSignals
        The hand's outputs, check inputs and timeout.
    clock : Clock, optional
        Time for the timeout (the robot's clock by default).
    """

    def __init__(
        self, robot: MelfaRobot, signals: HandSignals | None = None, clock: Clock | None = None
    ) -> None:
        self.robot = robot
        self.signals = signals or HandSignals()
        self.clock = clock or robot.clock
        self._connected = False
        self._holding = False

    @property
    def holding(self) -> bool:
        """Whether the check inputs last reported the hand closed."""
        return self._holding

    def connect(self) -> None:
        """Read the check inputs once (one cycle of the robot's link) to learn the hand's state.

        Raises
        ------
        DeviceError
            If the robot is not connected.
        """
        pose = self.robot.hold().tool
        self._connected = True
        reading = self._read_inputs(pose)
        self._holding = self.signals.reports(reading, closed=True)

    def close(self) -> None:
        """Stop taking commands; the hand stays as it is (a held bolt is not dropped)."""
        self._connected = False

    def grip(self) -> None:
        """Close the hand and wait for its check inputs (see `Gripper.grip`)."""
        self._switch(closed=True)

    def release(self) -> None:
        """Open the hand and wait for its check inputs (see `Gripper.release`)."""
        self._switch(closed=False)

    def _switch(self, closed: bool) -> None:
        if not self._connected:
            raise DeviceError("the gripper is not connected; call connect() first")
        s = self.signals
        pose = self.robot.hold().tool
        top = min(s.open_output, s.close_output)
        on, off = (s.close_output, s.open_output) if closed else (s.open_output, s.close_output)
        mask = (1 << (on - top)) | (1 << (off - top))
        request = IoRequest(top, IoType.OUT, mask, 1 << (on - top), IoType.OUT)
        self.robot.request_io(request)
        self.robot.command(pose)
        deadline = self.clock.now() + s.timeout
        while True:
            reading = self._read_inputs(pose)
            if s.reports(reading, closed):
                self._holding = closed
                return
            if self.clock.now() > deadline:
                states = ", ".join(f"input {n} = {int(bool(reading.bit(n)))}" for n in s.inputs)
                raise DeviceError(
                    f"the hand did not report {'closed' if closed else 'open'} within "
                    f"{s.timeout:g} s after output {on} was set ({states}); check the hand's "
                    f"air, its wiring and the signal numbers in the cell file's [gripper]"
                )

    def _read_inputs(self, pose: Pose) -> IoReading:
        """One cycle at `pose` that reads the check inputs; their reading."""
        self.robot.request_io(IoRequest(min(self.signals.inputs), read=IoType.IN))
        self.robot.command(pose)
        reading = self.robot.io
        assert reading is not None
        return reading
