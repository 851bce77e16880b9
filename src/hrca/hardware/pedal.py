"""A USB foot pedal as a `StepSignal`. Pedals present themselves as HID keyboards; `evdev`
(optional: ``pip install hrca[pedal]``) reads the key they send from /dev/input.

A press is a key-down event (EV_KEY, value 1) of the configured key; auto-repeat (2) is
ignored. A mechanical switch bounces, on closing and on opening: a key-down closer than
`debounce` to the key's previous change (down or up) is a bounce, merged into the press
before it. Event times for debouncing are the kernel's;
a press is stamped with the hrca clock when it is read.

Events come from any iterable of evdev-like events (``type``, ``code``, ``value``,
``timestamp()``), read by a thread; `EvdevPedal.open` builds one from an input device.
"""

from __future__ import annotations

import logging
import select
import threading
from collections import deque
from collections.abc import Iterable, Iterator
from types import ModuleType
from typing import Any

from hrca.devices import Clock, StepEvent, StepSignal
from hrca.errors import DeviceError, InvalidInputError
from hrca.hardware.clock import WallClock
from hrca.hardware.input_events import SocketEvents
from hrca.validation import positive_float

logger = logging.getLogger(__name__)

_EV_KEY = 1
_KEY_DOWN = 1
_POLL = 0.1


def _import_evdev() -> ModuleType:
    try:
        import evdev
    except ImportError as error:
        raise DeviceError(f"the foot pedal needs evdev ({error}); install hrca[pedal]") from error
    return evdev


def key_code(name: str) -> int:
    """The evdev code of a key name such as ``"KEY_B"``.

    Raises
    ------
    InvalidInputError
        If evdev knows no key of that name.
    """
    codes = _import_evdev().ecodes.ecodes
    if not name.startswith(("KEY_", "BTN_")) or name not in codes:
        raise InvalidInputError(
            f"pedal key must be an evdev key name such as 'KEY_B' or 'BTN_LEFT', got {name!r}"
        )
    return int(codes[name])


class _DeviceEvents:
    """The events of an evdev input device, until `close`."""

    def __init__(self, device: Any) -> None:
        self.device = device
        self._closed = threading.Event()

    def __iter__(self) -> Iterator[Any]:
        while not self._closed.is_set():
            ready, _, _ = select.select([self.device.fd], [], [], _POLL)
            if ready and not self._closed.is_set():
                yield from self.device.read()

    def close(self) -> None:
        self._closed.set()


class EvdevPedal(StepSignal):
    """Presses of one key from a stream of input events.

    Parameters
    ----------
    events : iterable
        Input events (evdev ``InputEvent`` or alike), read by a thread from `connect` on.
    key : str
        The key the pedal sends, e.g. ``"KEY_B"``.
    debounce : float
        A key-down closer than this to the key's previous change is a bounce [s].
    clock : Clock, optional
        Stamps the presses.

    Attributes
    ----------
    bounces : int
        Key-downs merged as bounces so far.
    """

    def __init__(
        self,
        events: Iterable[Any],
        key: str = "KEY_B",
        debounce: float = 0.05,
        clock: Clock | None = None,
    ) -> None:
        self.events = events
        self.key = key
        self.code = key_code(key)
        self.debounce = positive_float("debounce", debounce)
        self.clock = clock or WallClock()
        self.bounces = 0
        self._pressed: deque[StepEvent] = deque()
        self._arrived = threading.Condition()
        self._last_change: float | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._failure: str | None = None

    @classmethod
    def open(
        cls,
        device: str,
        key: str = "KEY_B",
        debounce: float = 0.05,
        grab: bool = True,
        clock: Clock | None = None,
    ) -> EvdevPedal:
        """A pedal on an input device.

        Parameters
        ----------
        device : str
            Path of the input device (e.g. /dev/input/by-id/…-event-kbd).
        key, debounce, clock
            As for `EvdevPedal`.
        grab : bool
            Keep its key presses from reaching other programs.

        Raises
        ------
        DeviceError
            If evdev is missing, the device cannot be opened (permissions: see
            docs/real-cell.md), or it has no such key.
        """
        evdev = _import_evdev()
        code = key_code(key)
        try:
            handle = evdev.InputDevice(device)
        except OSError as error:
            raise DeviceError(
                f"cannot open the pedal {device}: {error} (is the user in the group of the "
                "udev rule for it?)"
            ) from error
        keys = handle.capabilities().get(_EV_KEY, [])
        if code not in keys:
            handle.close()
            raise DeviceError(f"the pedal {device} ({handle.name}) sends no {key}")
        if grab:
            handle.grab()
        return cls(_DeviceEvents(handle), key, debounce, clock)

    def connect(self) -> None:
        """Start reading events."""
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._read, daemon=True, name="pedal")
        self._thread.start()

    def close(self) -> None:
        """Stop reading (and release the device); forget presses not yet taken."""
        self._stop.set()
        if isinstance(self.events, _DeviceEvents | SocketEvents):
            self.events.close()
        if self._thread is not None:
            self._thread.join(timeout=2 * _POLL)
            self._thread = None
        if isinstance(self.events, _DeviceEvents):
            self.events.device.close()
        self._pressed.clear()

    def _read(self) -> None:
        try:
            for event in self.events:
                if self._stop.is_set():
                    return
                self._take(event)
        except OSError as error:
            self._failure = f"the pedal stopped: {error}"
            logger.error(self._failure)
            with self._arrived:
                self._arrived.notify_all()

    def _take(self, event: Any) -> None:
        if event.type != _EV_KEY or event.code != self.code or event.value not in (0, _KEY_DOWN):
            return
        moment = float(event.timestamp())
        previous, self._last_change = self._last_change, moment
        if event.value != _KEY_DOWN:
            return
        if previous is not None and moment - previous < self.debounce:
            self.bounces += 1
            return
        with self._arrived:
            self._pressed.append(StepEvent(self.clock.now()))
            self._arrived.notify_all()

    def poll(self) -> StepEvent | None:
        """The oldest press not yet taken, or None.

        Raises
        ------
        DeviceError
            If the device failed (e.g. was unplugged) and no press is left.
        """
        with self._arrived:
            if self._pressed:
                return self._pressed.popleft()
        if self._failure is not None:
            raise DeviceError(self._failure)
        return None

    def wait(self, timeout: float) -> StepEvent | None:
        """Wait up to `timeout` [s] for a press; None if none came."""
        timeout = positive_float("timeout", timeout)
        with self._arrived:
            self._arrived.wait_for(lambda: self._pressed or self._failure, timeout)
        return self.poll()
