"""A UDP relay with faults, between a driver and the controller or sensor it talks to (the
protocol twin, or a real one): datagrams pass on both ways, and from a moment on, the
replies (peer → driver) are lost (one, or bursts of 2, 5 or 20), late, duplicated,
reordered or malformed, or the peer is gone for a second. Binds to 127.0.0.1.
"""

from __future__ import annotations

import selectors
import socket
import threading
import time
from dataclasses import dataclass

from hrca.errors import InvalidInputError

#: The link faults and what each does to the replies once armed.
LINK_FAULTS = {
    "lost_1": "one reply lost",
    "lost_2": "a burst of 2 replies lost",
    "lost_5": "a burst of 5 replies lost",
    "lost_20": "a burst of 20 replies lost",
    "late": "every reply 10 ms late for 0.5 s",
    "duplicated": "every reply sent twice for 0.5 s",
    "reordered": "replies swapped in pairs for 0.5 s",
    "malformed": "one reply cut to half its length, one with its bytes flipped",
    "gone_1s": "no reply for 1 s (the peer gone), then replies again",
}
#: How long the faults that last do [s].
SPELL = 0.5


@dataclass
class _Held:
    """A reply kept back: its bytes and when it is due [s, monotonic]."""

    data: bytes
    due: float


class FaultyUdpRelay:
    """Relays between a driver and `peer` (host, port), the replies faulty once `arm`ed.

    Parameters
    ----------
    peer : (str, int)
        Where the driver's datagrams go.
    fault : str
        One of `LINK_FAULTS`.

    Attributes
    ----------
    port : int
        The loopback port the driver sends to instead of the peer.
    """

    def __init__(self, peer: tuple[str, int], fault: str) -> None:
        if fault not in LINK_FAULTS:
            raise InvalidInputError(f"fault must be one of {sorted(LINK_FAULTS)}, got {fault!r}")
        self.peer, self.fault = peer, fault
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self._driver: tuple[str, int] | None = None
        self._armed: float | None = None
        self._dropped = 0
        self._held: list[_Held] = []
        self._pair: bytes | None = None
        self._malformed = 0
        self._running = True
        self._thread = threading.Thread(target=self._relay, name="udp-faults", daemon=True)
        self._thread.start()

    def arm(self) -> None:
        """The faults start now."""
        self._armed = time.monotonic()

    def close(self) -> None:
        """Stop relaying."""
        self._running = False
        self._thread.join(2.0)
        self.front.close()
        self.back.close()

    def __enter__(self) -> FaultyUdpRelay:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def _relay(self) -> None:
        selector = selectors.DefaultSelector()
        selector.register(self.front, selectors.EVENT_READ)
        selector.register(self.back, selectors.EVENT_READ)
        while self._running:
            for key, _ in selector.select(0.001):
                data, sender = key.fileobj.recvfrom(65536)
                if key.fileobj is self.front:
                    self._driver = sender
                    self.back.sendto(data, self.peer)
                else:
                    self._reply(data)
            self._send_due()
        selector.close()

    def _reply(self, data: bytes) -> None:
        now = time.monotonic()
        since = None if self._armed is None else now - self._armed
        if since is None:
            return self._send(data)
        fault = self.fault
        if fault.startswith("lost_"):
            if self._dropped < int(fault[5:]):
                self._dropped += 1
                return None
            return self._send(data)
        if fault == "gone_1s":
            return None if since < 1.0 else self._send(data)
        if since >= SPELL:
            return self._send(data)
        if fault == "late":
            self._held.append(_Held(data, now + 0.010))
            return None
        if fault == "duplicated":
            self._send(data)
            return self._send(data)
        if fault == "reordered":
            if self._pair is None:
                self._pair = data
                return None
            first, self._pair = self._pair, None
            self._send(data)
            return self._send(first)
        # malformed: one reply cut short, the next with its bytes flipped, then as sent
        self._malformed += 1
        if self._malformed == 1:
            return self._send(data[: len(data) // 2])
        if self._malformed == 2:
            return self._send(bytes(b ^ 0xFF for b in data))
        return self._send(data)

    def _send_due(self) -> None:
        now = time.monotonic()
        while self._held and self._held[0].due <= now:
            self._send(self._held.pop(0).data)

    def _send(self, data: bytes) -> None:
        if self._driver is not None:
            self.front.sendto(data, self._driver)
