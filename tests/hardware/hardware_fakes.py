"""Wire-protocol fakes of the real cell's peers, on loopback: a MELFA controller speaking Mxt,
an ATI Net F/T speaking RDT, and a MELFA program printing P_FsCurD over TCP.

They decode and encode packets with their own `struct` layouts written from the protocol
description (not with hrca's codecs), so a layout error in a driver shows up as a mismatch.
"""

from __future__ import annotations

import math
import select
import socket
import struct
import threading
import time
from collections import deque

import numpy as np

from hrca.geometry import Pose
from hrca.hardware.melfa import MelfaRobot
from hrca.hardware.netft import NetFTSensor

#: Joint limits of the fake arm (6, 2) [rad].
JOINT_LIMITS = np.array([[-4.0, 4.0]] * 6)


def wait_for(condition, timeout: float = 2.0) -> bool:
    """Poll `condition()` until it is true or `timeout` [s] passes; returns its last value."""
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.002)
    return bool(condition())


def arm_cell_file(path, melfa_port: int, netft_port: int, extra: str = ""):
    """Write a cell file of an arm and a Net F/T on these ports of loopback (a 0 kg tool),
    with `extra` TOML appended; returns `path`."""
    path.write_text(
        f"""version = 1
[robot]
host = "127.0.0.1"
port = {melfa_port}
controller = "CR800"
max_step_m = 0.001
max_step_rad = 0.01
max_lost = 50
joint_limits_deg = [[-230, 230], [-230, 230], [-230, 230], [-230, 230], [-230, 230], [-230, 230]]
[force_torque]
kind = "netft"
host = "127.0.0.1"
port = {netft_port}
rate_hz = 500.0
counts_per_force = 1000000.0
counts_per_torque = 1000000.0
force_range_n = 200.0
torque_range_nm = 4.0
[force_torque.T_tool_sensor]
position_m = [0.0, 0.0, -0.145]
[tool]
mass_kg = 0.0
centre_of_mass_m = [0.0, 0.0, 0.0]
{extra}"""
    )
    return path


def melfa_robot(fake: FakeMelfa, **options) -> MelfaRobot:
    """A MelfaRobot on the fake's port; unless told otherwise it waits 50 ms for a reply, so
    that a starved test machine does not turn slow replies into lost ones."""
    options.setdefault("reply_timeout", 0.05)
    return MelfaRobot("127.0.0.1", JOINT_LIMITS, port=fake.port, **options)


# --- Mxt ------------------------------------------------------------------------------------

MXT_SIZE = 196
# Offsets of the Mxt layout.
HEAD = struct.Struct("<HHHH")  # 0: command, send_type, recv_type, reserve
POSE = struct.Struct("<ffffffffII")  # 8: x y z a b c l1 l2 sflg1 sflg2
JOINT = struct.Struct("<ffffffff")  # 8: j1..j8
TAIL = struct.Struct("<HHHHHHI")  # 48: io types, bit top/mask, io data, TCount, CCount
BLOCK = struct.Struct("<HH")  # 64, 108, 152: recv_type_n, reserve; then 40 bytes of data


class FakeMelfa:
    """A MELFA controller in Mxt: every `period` it answers the commands received since the
    last tick with its feedback, after moving the pose (or the joints) to the target at once.

    Its toy kinematics: joints = (x, y, z [m], a, b, c [rad]). It counts in `t_count` the
    ticks without a command once commands started. Fault knobs: `inject(kind, n)` applies to
    the next n replies: "drop", "duplicate", "late" (sent just before the next reply),
    "reorder" (sent just after the next reply), "short" (100 bytes), "nan" (NaN pose),
    "bad_command" (command code 7); `silence()` stops all replies.

    I/O (a hand on the tool): an OUT request writes general outputs; each input signal
    follows the output of the same number `io_delay` [s] later (a hand's check signals
    following its valves; `math.inf`: stuck); a reply carries the 16 signals asked for, their
    type in send_io_type and recv_io_type. Each command's I/O fields (and its bytes) are in
    `received`.
    """

    def __init__(self, period: float = 0.0035, pose=(400.0, 0.0, 400.0, math.pi, 0.0, 0.0)):
        self.period = period
        self.pose = [float(v) for v in pose] + [0.0, 0.0]
        self.sflg = (7, 0)
        self.joints = self._joints_of(self.pose)
        self.t_count = 0
        self.received: list[dict] = []
        self.errors: list[str] = []
        self.faults: deque[str] = deque()
        self.silent = False
        self.io_delay = 0.05
        self.outputs: dict[int, bool] = {}
        self._output_changes: list[tuple[float, int, bool]] = []
        self._held: list[tuple[bytes, str]] = []
        self._started = False
        self._lock = threading.Lock()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @staticmethod
    def _joints_of(pose):
        return [pose[0] / 1e3, pose[1] / 1e3, pose[2] / 1e3, pose[3], pose[4], pose[5], 0.0, 0.0]

    def inject(self, kind: str, n: int = 1) -> None:
        with self._lock:
            self.faults.extend([kind] * n)

    def silence(self) -> None:
        self.silent = True

    def stop(self) -> None:
        self._running = False
        self._thread.join(2.0)
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *args):
        self.stop()

    def input(self, signal: int) -> bool:
        """The input `signal` now: the last output change at least `io_delay` old."""
        now = time.monotonic()
        state = False
        for when, number, value in self._output_changes:
            if number == signal and when + self.io_delay <= now:
                state = value
        return state

    def _io(self, send_io, recv_io, bit_top, bit_mask, io_data) -> int:
        """Apply a command's I/O fields; the 16 signals its reply carries."""
        if send_io not in (0, 1) or recv_io not in (0, 1, 2):
            self.errors.append(f"I/O types {send_io}, {recv_io}")
        if send_io == 1:
            now = time.monotonic()
            for bit in range(16):
                if bit_mask >> bit & 1:
                    value = bool(io_data >> bit & 1)
                    self.outputs[bit_top + bit] = value
                    self._output_changes.append((now, bit_top + bit, value))
        if recv_io == 1:
            states = [self.outputs.get(bit_top + bit, False) for bit in range(16)]
        elif recv_io == 2:
            states = [self.input(bit_top + bit) for bit in range(16)]
        else:
            return 0
        return sum(1 << bit for bit, on in enumerate(states) if on)

    def position_m(self) -> np.ndarray:
        return np.array(self.pose[:3]) / 1e3

    def _run(self) -> None:
        pending: list[tuple[bytes, tuple]] = []
        next_tick = time.monotonic() + self.period
        while self._running:
            wait = next_tick - time.monotonic()
            if wait > 0.0:
                ready, _, _ = select.select([self.sock], [], [], wait)
                if ready:
                    pending.append(self.sock.recvfrom(1024))
                continue
            if self._started and not pending:
                self.t_count = (self.t_count + 1) % 65536
            for data, address in pending:
                self._handle(data, address)
            pending.clear()
            next_tick += self.period
            if next_tick < time.monotonic():
                next_tick = time.monotonic() + self.period

    def _handle(self, data: bytes, address) -> None:
        if len(data) != MXT_SIZE:
            self.errors.append(f"command of {len(data)} bytes")
            return
        command, send_type, recv_type, reserve = HEAD.unpack_from(data, 0)
        *io, _t_count, c_count = TAIL.unpack_from(data, 48)
        blocks = [BLOCK.unpack_from(data, 64 + 44 * i)[0] for i in range(3)]
        record = {
            "command": command,
            "send_type": send_type,
            "recv_type": recv_type,
            "c_count": c_count,
            "blocks": blocks,
            "io": tuple(io),
            "raw": data,
        }
        if reserve != 0:
            self.errors.append(f"non-zero reserve in command {c_count}")
        io_reply = (io[1], io[2], self._io(*io))
        if command == 1 and send_type == 1:
            values = POSE.unpack_from(data, 8)
            record["pose"] = values[:8]
            record["sflg"] = values[8:]
            self.pose = list(values[:8])
            self.joints = self._joints_of(self.pose)
        elif command == 1 and send_type == 2:
            values = JOINT.unpack_from(data, 8)
            record["joints"] = values
            self.joints = list(values)
            self.pose = [v * 1e3 for v in values[:3]] + list(values[3:6]) + [0.0, 0.0]
        elif command == 1:
            self.errors.append(f"MOVE with send type {send_type}")
        elif command not in (0, 255):
            self.errors.append(f"unknown command {command}")
        self.received.append(record)
        if command == 255:
            return
        if command == 1:
            self._started = True
        if recv_type != 7 or blocks[0] != 8:
            self.errors.append(f"asked for recv types {recv_type}, {blocks}")
        self._reply(self._feedback(command, send_type, c_count, io_reply), address)

    def _feedback(self, command: int, send_type: int, c_count: int, io=(0, 0, 0)) -> bytes:
        out = bytearray(MXT_SIZE)
        HEAD.pack_into(out, 0, command, send_type, 7, 0)
        POSE.pack_into(out, 8, *self.pose, *self.sflg)
        kind, bit_top, io_data = io
        TAIL.pack_into(out, 48, kind, kind, bit_top, 0, io_data, self.t_count, c_count)
        BLOCK.pack_into(out, 64, 8, 0)
        JOINT.pack_into(out, 68, *self.joints)
        return bytes(out)

    def _reply(self, packet: bytes, address) -> None:
        if self.silent:
            return
        with self._lock:
            fault = self.faults.popleft() if self.faults else None
        for held, _when in [h for h in self._held if h[1] == "before"]:
            self.sock.sendto(held, address)
        after = [h for h in self._held if h[1] == "after"]
        self._held = []
        if fault == "drop":
            pass
        elif fault == "duplicate":
            self.sock.sendto(packet, address)
            self.sock.sendto(packet, address)
        elif fault == "late":
            self._held.append((packet, "before"))
        elif fault == "reorder":
            self._held.append((packet, "after"))
        elif fault == "short":
            self.sock.sendto(packet[:100], address)
        elif fault == "nan":
            broken = bytearray(packet)
            struct.pack_into("<f", broken, 8, float("nan"))
            self.sock.sendto(bytes(broken), address)
        elif fault == "bad_command":
            broken = bytearray(packet)
            struct.pack_into("<H", broken, 0, 7)
            self.sock.sendto(bytes(broken), address)
        else:
            self.sock.sendto(packet, address)
        for held, _ in after:
            self.sock.sendto(held, address)


# --- RDT --------------------------------------------------------------------------------------

REQUEST = struct.Struct(">HHI")  # 0x1234, command, sample count
RECORD = struct.Struct(">III6i")  # rdt_sequence, ft_sequence, status, Fx Fy Fz Tx Ty Tz counts


class FakeNetFT:
    """An ATI Net F/T: honours start (2), stop (0) and bias (0x42) requests, and streams RDT
    records of `wrench` (6,) [N, N·m] less its bias at `rate` [Hz] to whoever asked.

    Fault knobs for the next records: `inject(kind, n)` with "drop", "duplicate", "reorder",
    "short"; `status` is sent as is; `paused` holds the stream back.
    """

    def __init__(
        self, rate: float = 500.0, counts_per_force=1_000_000, counts_per_torque=1_000_000
    ):
        self.rate = rate
        self.cpf = counts_per_force
        self.cpt = counts_per_torque
        self.wrench = np.zeros(6)
        self.bias = np.zeros(6)
        self.status = 0
        self.paused = False
        self.requests: list[tuple[int, int, int]] = []
        self.faults: deque[str] = deque()
        self.sent = 0
        self._sequence = 0
        self._client = None
        self._remaining = 0
        self._held: bytes | None = None
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def inject(self, kind: str, n: int = 1) -> None:
        self.faults.extend([kind] * n)

    def stop(self) -> None:
        self._running = False
        self._thread.join(2.0)
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *args):
        self.stop()

    def sensor(self, **options):
        """A NetFTSensor on the fake's port, identity sensor frame, ±200 N, ±4 N·m."""
        return NetFTSensor(
            "127.0.0.1",
            self.cpf,
            self.cpt,
            self.rate,
            options.pop("T_tool_sensor", Pose()),
            options.pop("force_range", 200.0),
            options.pop("torque_range", 4.0),
            port=self.port,
            **options,
        )

    def streaming(self) -> bool:
        return self._client is not None

    def _run(self) -> None:
        next_sample = time.monotonic()
        while self._running:
            wait = next_sample - time.monotonic() if self._client else 0.01
            if wait > 0.0:
                ready, _, _ = select.select([self.sock], [], [], wait)
                if ready:
                    data, address = self.sock.recvfrom(64)
                    self._request(data, address)
                continue
            if not self.paused:
                self._send_record()
            next_sample += 1.0 / self.rate
            if next_sample < time.monotonic() - 0.1:
                next_sample = time.monotonic()

    def _request(self, data: bytes, address) -> None:
        header, command, count = REQUEST.unpack(data)
        self.requests.append((header, command, count))
        if header != 0x1234:
            return
        if command == 2:
            self._client, self._remaining = address, count
        elif command == 0:
            self._client = None
        elif command == 0x42:
            self.bias = self.wrench.copy()

    def _send_record(self) -> None:
        self._sequence += 1
        value = self.wrench - self.bias
        counts = np.concatenate((value[:3] * self.cpf, value[3:] * self.cpt))
        counts = np.clip(np.round(counts), -(2**31), 2**31 - 1).astype(int)
        packet = RECORD.pack(self._sequence, self._sequence, self.status, *counts)
        fault = self.faults.popleft() if self.faults else None
        out: list[bytes] = []
        if fault == "drop":
            pass
        elif fault == "duplicate":
            out = [packet, packet]
        elif fault == "reorder":
            self._held = packet
        elif fault == "short":
            out = [packet[:20]]
        else:
            out = [packet]
            if self._held is not None:
                out.append(self._held)
                self._held = None
        for item in out:
            self.sock.sendto(item, self._client)
        self.sent += 1
        if self._remaining:
            self._remaining -= 1
            if self._remaining == 0:
                self._client = None


# --- P_FsCurD over TCP ---------------------------------------------------------------------


class FakeFsPrinter:
    """A MELFA program that prints P_FsCurD to the PC over TCP at `rate` [Hz], in the form
    ``(+1.00,+2.00,+3.00,+0.10,+0.20,+0.30,+0.00,+0.00)(0,0)`` and CR."""

    def __init__(self, rate: float = 200.0):
        self.rate = rate
        self.wrench = np.zeros(6)
        self.garbage_next = 0
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", 0))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self._running = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._running = False
        self._thread.join(2.0)
        self.server.close()

    def __enter__(self):
        return self

    def __exit__(self, *args):
        self.stop()

    def _run(self) -> None:
        self.server.settimeout(0.1)
        while self._running:
            try:
                client, _ = self.server.accept()
            except TimeoutError:
                continue
            with client:
                while self._running:
                    if self.garbage_next:
                        self.garbage_next -= 1
                        line = "(+1.0,+2.0)(0,0)"
                    else:
                        values = ",".join(f"{v:+.3f}" for v in self.wrench)
                        line = f"({values},+0.00,+0.00)(0,0)"
                    try:
                        client.sendall(line.encode() + b"\r")
                    except OSError:
                        break
                    time.sleep(1.0 / self.rate)


# --- the pedal ------------------------------------------------------------------------------


class FakePedal:
    """A USB foot pedal's evdev events, as `EvdevPedal` reads them from an input device: each
    `press()` sends key-down then key-up of `key` (with their SYN reports) stamped now; the
    iteration waits for events and ends at `close()`."""

    def __init__(self, key: str = "KEY_B") -> None:
        import queue

        import evdev

        self.evdev = evdev
        self.code = evdev.ecodes.ecodes[key]
        self.presses = 0
        self._queue: queue.Queue = queue.Queue()
        self._closed = threading.Event()

    def press(self) -> None:
        now = time.time()
        for t, value in ((now, 1), (now + 0.08, 0)):
            seconds = int(t)
            micro = round((t - seconds) * 1e6)
            ecodes = self.evdev.ecodes
            self._queue.put(self.evdev.InputEvent(seconds, micro, ecodes.EV_KEY, self.code, value))
            self._queue.put(self.evdev.InputEvent(seconds, micro, ecodes.EV_SYN, 0, 0))
        self.presses += 1

    def close(self) -> None:
        self._closed.set()

    def __iter__(self):
        import queue

        while not self._closed.is_set():
            try:
                yield self._queue.get(timeout=0.05)
            except queue.Empty:
                continue
