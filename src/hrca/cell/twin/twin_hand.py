"""The twin's gripper as a double-solenoid MELFA hand on the controller's general I/O (what
`hrca.hardware.melfa_hand.MelfaGripper` drives over the Mxt I/O fields).

Setting the close output (with the open output clear) closes the hand: `duration` [s] of
simulated time later it holds the bolt (the weld on, where the bolt's tip is within reach;
otherwise the fingers close on nothing) and the check inputs report closed. Setting the open
output lets the bolt go at once and reports open `duration` later. Other outputs are kept and
read back; other inputs read 0.
"""

from __future__ import annotations

import logging

from hrca.errors import DeviceError
from hrca.hardware.melfa_hand import HandSignals
from hrca.sim.cell import SimCell
from hrca.sim.gripper import let_go, take_bolt

logger = logging.getLogger(__name__)

#: Signals one Mxt I/O request covers.
_SPAN = 16


class TwinHand:
    """The hand's signals over the twin's gripper.

    Parameters
    ----------
    cell : SimCell
        The twin (its physics steps bring the hand's switching).
    signals : HandSignals
        Signal numbers of the cell file's ``[gripper]``.
    duration : float
        How long opening or closing takes [s] (simulated time).
    """

    def __init__(self, cell: SimCell, signals: HandSignals, duration: float = 0.2) -> None:
        self.cell = cell
        self.signals = signals
        self.duration = duration
        self._outputs: dict[int, bool] = {}
        self.closed = cell.bolt_held
        self._switch: tuple[float, bool] | None = None
        cell.on_step(self._on_step)

    def write(self, bit_top: int, bit_mask: int, io_data: int) -> None:
        """Write the `bit_mask` bits of `io_data` to the outputs from `bit_top`."""
        for bit in range(_SPAN):
            if bit_mask >> bit & 1:
                self._outputs[bit_top + bit] = bool(io_data >> bit & 1)
        s = self.signals
        close = self._outputs.get(s.close_output, False)
        open_ = self._outputs.get(s.open_output, False)
        if close == open_:
            return
        if not close:
            let_go(self.cell)
        if self._switch is None or self._switch[1] is not close:
            self._switch = (self.cell.time + self.duration, close)

    def outputs(self, bit_top: int) -> int:
        """The 16 outputs from `bit_top` as bits."""
        return sum(1 << b for b in range(_SPAN) if self._outputs.get(bit_top + b, False))

    def inputs(self, bit_top: int) -> int:
        """The 16 inputs from `bit_top` as bits (the check inputs, others 0)."""
        s = self.signals
        states = {s.closed_input: self.closed, s.opened_input: not self.closed}
        return sum(1 << b for b in range(_SPAN) if states.get(bit_top + b, False))

    def _on_step(self) -> None:
        if self._switch is None or self.cell.time + 1e-9 < self._switch[0]:
            return
        closing = self._switch[1]
        self._switch = None
        if closing and not self.cell.bolt_held:
            try:
                take_bolt(self.cell)
            except DeviceError as error:
                logger.warning("the twin's hand closed on nothing: %s", error)
        self.closed = closing
