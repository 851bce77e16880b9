"""The cell's pedal and an operator panel's virtual pedal as one step signal: presses from
either go to the session, once each, with who pressed; a press is for the step it was made
in, so a second browser pressing for the same step, or a page that had not seen the step
change, presses nothing."""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable

from hrca.devices import Clock, StepEvent, StepSignal
from hrca.validation import positive_float

#: The longest a wait on the virtual pedal blocks before looking at the panel's presses [s].
POLL = 0.01


class SharedPedal(StepSignal):
    """The presses of `pedal` (the cell's, where it has one) and of `press` (the panel's).

    Parameters
    ----------
    pedal : StepSignal, optional
        The cell's pedal (in the twin, its simulated pedal: waiting on it lets the physics
        run).
    clock : Clock
        Stamps the panel's presses.
    on_press : callable, optional
        Told of every press that counts, with its time and source: a panel press when it is
        accepted (``"panel"``), a press of the cell's pedal when it is taken (``"pedal"``).
    """

    def __init__(
        self,
        pedal: StepSignal | None,
        clock: Clock,
        on_press: Callable[[float, str], None] | None = None,
    ) -> None:
        self.pedal, self.clock, self.on_press = pedal, clock, on_press
        self._lock = threading.Lock()
        self._presses: deque[StepEvent] = deque()
        self._step = 0
        self._pressed_in: int | None = None

    @property
    def step(self) -> int:
        """The number of the step the session is in (counted up by `new_step`)."""
        return self._step

    def new_step(self) -> int:
        """The session entered a new step: presses made for earlier ones are void."""
        with self._lock:
            self._step += 1
            self._presses.clear()
            return self._step

    def press(self, step: int) -> str | None:
        """A press on the panel, made while it showed step number `step` (any thread).

        Returns
        -------
        str or None
            None if taken; else why not (the page had not seen the step change, or this
            step has had its press).
        """
        with self._lock:
            if step != self._step:
                return "the step has changed since the page showed it; look again"
            if self._pressed_in == step:
                return "the pedal was pressed already for this step"
            self._pressed_in = step
            event = StepEvent(self.clock.now())
            self._presses.append(event)
        if self.on_press is not None:
            self.on_press(event.time, "panel")
        return None

    def connect(self) -> None:
        """The cell's pedal connects with the cell's devices, not here."""

    def close(self) -> None:
        """Forget the panel's presses not yet taken."""
        with self._lock:
            self._presses.clear()

    def poll(self) -> StepEvent | None:
        """The oldest press not yet taken (the cell's pedal first), or None."""
        if self.pedal is not None:
            event = self.pedal.poll()
            if event is not None:
                with self._lock:
                    self._pressed_in = self._step
                return self._taken(event, "pedal")
        with self._lock:
            return self._presses.popleft() if self._presses else None

    def wait(self, timeout: float) -> StepEvent | None:
        """Wait up to `timeout` [s] for a press from either (on the cell's pedal in slices
        of `POLL`, so the twin's physics runs meanwhile)."""
        timeout = positive_float("timeout", timeout)
        end = self.clock.now() + timeout
        while True:
            event = self.poll()
            left = end - self.clock.now()
            if event is not None or left <= 0:
                return event
            if self.pedal is not None:
                event = self.pedal.wait(min(POLL, left))
                if event is not None:
                    with self._lock:
                        self._pressed_in = self._step
                    return self._taken(event, "pedal")
            else:
                self.clock.sleep(min(POLL, left))

    def _taken(self, event: StepEvent, source: str) -> StepEvent:
        if self.on_press is not None:
            self.on_press(event.time, source)
        return event
