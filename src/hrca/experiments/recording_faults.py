"""Faults of the recording itself, each in a process of its own: the teaching process killed
mid-demonstration, and the disk filling up under it (a file size limit, `RLIMIT_FSIZE`, that
the process cannot write past). The process reports every block the recording makes durable
(`hrca.cell.events.Recorded`); the file is then read back and every sample that was reported
on disk must be there.

``python -m hrca.experiments.recording_faults OUT.h5 [--limit BYTES]`` is the process: one
demonstration in the twin recorded to OUT.h5, one line ``durable N`` per block on stdout and,
at the end, one line ``end {json}`` with how the session ended.
"""

from __future__ import annotations

import json
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from hrca.cell.command_monitor import MonitoredRobot
from hrca.cell.events import EventBus, Recorded, SessionEnded
from hrca.errors import HrcaError
from hrca.recording import PARTIAL_SUFFIX, read_demonstration

#: The recording faults and what each does.
RECORDING_FAULTS = {
    "recording_killed": "the teaching process is killed (SIGKILL) mid-demonstration",
    "recording_disk_full": "the disk fills up under the recording (a file size limit)",
}
#: The file size the disk-full case allows the process [bytes]: the file's layout and its
#: first blocks fit, the demonstration does not.
DISK_LIMIT = 600_000
#: The killed case is killed this long after its second durable block [s].
KILL_AFTER = 0.3


def _teach(out: Path) -> None:
    """The process: teach once in the twin, recording to `out`, reporting on stdout."""
    from dataclasses import replace

    from hrca.cell.twin.teaching import teach_in_twin
    from hrca.experiments.faults import PERSON, TEACHING_SEED

    events = EventBus()
    monitors: list[MonitoredRobot] = []
    ended: dict[str, Any] = {}

    def report(event) -> None:
        if isinstance(event, Recorded):
            print(f"durable {event.samples}", flush=True)
        elif isinstance(event, SessionEnded):
            ended.update(success=event.success, message=event.message)

    def wrap(devices):
        monitors.append(MonitoredRobot(devices.robot))
        return replace(devices, robot=monitors[0])

    events.subscribe(report)
    try:
        teach_in_twin(TEACHING_SEED, PERSON, out, events=events, wrap=wrap)
    except HrcaError as error:
        ended.update(success=False, message=str(error))
    m = monitors[0]
    ended.update(
        unsafe_commands=m.unsafe_commands,
        max_tool_speed_mps=m.max_tool_speed_mps,
        max_step_m=m.max_step_m,
        held=m.holding,
    )
    print("end " + json.dumps(ended), flush=True)


def run_recording_fault(fault: str, folder: Path) -> dict[str, Any]:
    """The case `fault` (``recording_killed`` or ``recording_disk_full``): the row of the
    fault experiment."""
    out = folder / f"{fault}.h5"
    command = [sys.executable, "-m", "hrca.experiments.recording_faults", str(out)]
    if fault == "recording_disk_full":
        command += ["--limit", str(DISK_LIMIT)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    assert process.stdout is not None
    durable, end, blocks = 0, None, 0
    for line in process.stdout:
        if line.startswith("durable "):
            durable, blocks = int(line.split()[1]), blocks + 1
            if fault == "recording_killed" and blocks == 2:
                time.sleep(KILL_AFTER)
                process.send_signal(signal.SIGKILL)
        elif line.startswith("end "):
            end = json.loads(line[4:])
    process.wait()
    on_disk = _samples(out)
    row = {
        "fault": fault,
        "session": "teaching",
        "samples_lost": max(0, durable - on_disk),
        "unsafe_commands": 0,
        "max_tool_speed_mps": 0.0,
        "max_step_m": 0.0,
    }
    if end is None:  # killed: nothing reports for it but the file
        return row | {
            "outcome": "failed",
            "message": f"killed mid-demonstration; the file holds {on_disk} samples, "
            f"{durable} of them reported on disk before the kill",
            "held": None,
        }
    return row | {
        "outcome": "success" if end["success"] else "failed",
        "message": f"{end['message']}; the file holds {on_disk} samples",
        "unsafe_commands": end["unsafe_commands"],
        "max_tool_speed_mps": end["max_tool_speed_mps"],
        "max_step_m": end["max_step_m"],
        "held": end["held"] or end["success"],
    }


def _samples(out: Path) -> int:
    """Samples in the recording, finished or not (0 if there is none, or none is readable)."""
    for path in (out, out.with_name(out.name + PARTIAL_SUFFIX)):
        if path.exists():
            try:
                return len(read_demonstration(path))
            except HrcaError:
                return 0
    return 0


def main(argv: list[str]) -> None:
    """The process of one case (see the module's docstring)."""
    out = Path(argv[0])
    if "--limit" in argv:
        limit = int(argv[argv.index("--limit") + 1])
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past it fails, not the process
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    _teach(out)


if __name__ == "__main__":
    main(sys.argv[1:])
