"""The twin's foot pedal as a stream of Linux input_event records on a TCP socket on
loopback (`hrca.hardware.input_events`), what a ``kind = "socket"`` pedal reads: each press
is key-down, SYN_REPORT, and `PRESS_TIME` later key-up, SYN_REPORT, each sent when it
happens, stamped with the wall clock, to every connected reader. Presses asked for while the
pedal is down follow one another, `PRESS_TIME` apart (`press` never waits)."""

from __future__ import annotations

import contextlib
import logging
import queue
import select
import socket
import threading
import time

from hrca.errors import DeviceError
from hrca.hardware.input_events import InputEvent, encode_event, key_event
from hrca.hardware.pedal import key_code

logger = logging.getLogger(__name__)

#: How long a press holds the key down [s].
PRESS_TIME = 0.08


class PedalEventServer:
    """Serves a pedal's input events.

    Parameters
    ----------
    key : str
        The evdev key name the pedal sends (e.g. ``"KEY_B"``).
    port : int
        TCP port on 127.0.0.1 (0: any free one, see `port`).
    """

    def __init__(self, key: str = "KEY_B", port: int = 0) -> None:
        self.code = key_code(key)
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind(("127.0.0.1", int(port)))
        except OSError as error:
            self.listener.close()
            raise DeviceError(f"cannot serve the pedal on 127.0.0.1:{port}: {error}") from error
        self.listener.listen(4)
        self.port = self.listener.getsockname()[1]
        self.presses = 0
        self._asked: queue.Queue[None] = queue.Queue()
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._running = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def readers(self) -> int:
        """Readers connected now."""
        with self._lock:
            return len(self._clients)

    def start(self) -> None:
        """Accept readers in a thread."""
        self._running.set()
        self._thread = threading.Thread(target=self._accept, daemon=True, name="pedal-twin")
        self._thread.start()
        self._presser = threading.Thread(target=self._press, daemon=True, name="pedal-presses")
        self._presser.start()

    def stop(self) -> None:
        """Stop serving; the readers' connections close."""
        self._running.clear()
        if self._thread is not None:
            self._thread.join(2.0)
            self._presser.join(2.0)
        with self._lock:
            for client in self._clients:
                client.close()
            self._clients.clear()
        self.listener.close()

    def press(self) -> None:
        """Press the pedal (now, or once a press before it is over)."""
        self._asked.put(None)

    def _press(self) -> None:
        while self._running.is_set():
            try:
                self._asked.get(timeout=0.05)
            except queue.Empty:
                continue
            self._send(*key_event(self.code, 1, time.time()))
            time.sleep(PRESS_TIME)
            self._send(*key_event(self.code, 0, time.time()))
            time.sleep(PRESS_TIME)
            self.presses += 1
            logger.info("pedal pressed (%d readers)", self.readers)

    def _send(self, *events: InputEvent) -> None:
        data = b"".join(encode_event(e) for e in events)
        with self._lock:
            for client in list(self._clients):
                try:
                    client.sendall(data)
                except OSError:
                    self._clients.remove(client)
                    client.close()

    def _accept(self) -> None:
        while self._running.is_set():
            ready, _, _ = select.select([self.listener], [], [], 0.05)
            if not ready:
                continue
            with contextlib.suppress(OSError):
                client, _ = self.listener.accept()
                with self._lock:
                    self._clients.append(client)
