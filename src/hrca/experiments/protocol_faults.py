"""Faults of the links, through whole assemblies on the protocol twin (`hrca.cell.twin.
protocol_server`): the real drivers talk to the twin through a faulty UDP relay
(`hrca.experiments.udp_faults`) on the Mxt link or on the RDT stream, armed 0.5 s into the
insertion, with the command monitor between the session and the driver."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hrca.assembly.skill import Skill
from hrca.cell.command_monitor import MonitoredRobot
from hrca.cell.config import load_cell_config
from hrca.cell.devices import CellDevices
from hrca.cell.events import CycleSample, EventBus, StepChanged
from hrca.cell.real import assemble_on_cell
from hrca.cell.twin.protocol_cell_file import protocol_cell_file, with_port
from hrca.cell.twin.protocol_server import ProtocolTwin
from hrca.cell.twin.scripted_person import Mode
from hrca.errors import HrcaError
from hrca.experiments.udp_faults import LINK_FAULTS, FaultyUdpRelay
from hrca.sim.carry import hole_poses_now
from hrca.vision.pipeline import Detector

#: The links a relay can sit on: the cell file's table of each.
LINKS = {"mxt": "robot", "rdt": "force_torque"}
#: The link faults of the experiment: every one on Mxt, the stream's worst on RDT.
PROTOCOL_FAULTS = {f"mxt_{k}": f"Mxt: {v}" for k, v in LINK_FAULTS.items()} | {
    f"rdt_{k}": f"RDT: {LINK_FAULTS[k]}" for k in ("lost_20", "gone_1s", "malformed", "duplicated")
}
#: The twin's scene and the target hole of the cases.
SCENE, HOLE = 1003, 1
#: The faults start this long into the insertion [s].
ARM_AFTER = 0.5


def run_protocol_fault(
    fault: str, skill: Skill, detector: Detector, folder: Path, template: Path
) -> dict[str, Any]:
    """One assembly through the real drivers with `fault` on its link; the row of the fault
    experiment."""
    link, kind = fault.split("_", 1)
    table = LINKS[link]
    folder = folder / fault
    folder.mkdir(parents=True, exist_ok=True)
    served = load_cell_config(protocol_cell_file(template, folder))
    monitors: list[MonitoredRobot] = []

    def wrap(devices: CellDevices) -> CellDevices:
        monitors.append(MonitoredRobot(devices.robot))
        return replace(devices, robot=monitors[0])

    with (
        ProtocolTwin(served, SCENE, Mode.ASSEMBLE) as twin,
        FaultyUdpRelay(("127.0.0.1", served.device(table).port), kind) as relay,
    ):
        text = with_port(served.path.read_text(encoding="utf-8"), table, relay.port)
        (folder / "driver-cell.toml").write_text(text, encoding="utf-8")
        config = load_cell_config(folder / "driver-cell.toml")
        events = EventBus()
        events.subscribe(_arming(relay))
        try:
            outcome = assemble_on_cell(config, skill, detector, HOLE, events=events, wrap=wrap)
            message, success = outcome.message, outcome.success
        except HrcaError as error:
            message, success = str(error), False
        truth = hole_poses_now(twin.cell)[HOLE]
        tip = truth.inverse().transform(twin.cell.bolt_pose().position)
        in_hole = bool(
            tip[2] <= -0.010 and np.hypot(tip[0], tip[1]) <= 1e-3 and not twin.cell.bolt_held
        )
    monitor = monitors[0] if monitors else None
    return {
        "fault": fault,
        "session": "assembly (protocol twin)",
        "outcome": "success" if success and in_hole else "failed",
        "message": message,
        "unsafe_commands": 0 if monitor is None else monitor.unsafe_commands,
        "max_tool_speed_mps": 0.0 if monitor is None else monitor.max_tool_speed_mps,
        "max_step_m": 0.0 if monitor is None else monitor.max_step_m,
        "samples_lost": 0,
        "held": (success and in_hole) or (monitor is not None and monitor.holding),
        "hold_s": None,
    }


def _arming(relay: FaultyUdpRelay):
    """A subscriber that arms `relay` `ARM_AFTER` into the insertion."""
    start: list[float] = []

    def listen(event) -> None:
        if isinstance(event, StepChanged) and event.step == "insert":
            start.append(event.time)
        elif isinstance(event, CycleSample) and len(start) == 1:
            if event.time < start[0] + ARM_AFTER:
                return
            relay.arm()
            start.append(event.time)

    return listen
