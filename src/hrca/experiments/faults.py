"""Whole sessions under faults: a teaching or an assembly in the twin with one fault injected
(`hrca.experiments.fault_injection`), a command monitor (`hrca.cell.command_monitor`)
between the session and the robot, and the demonstration's samples counted against the file.
Each case says how the session ended, whether the robot was left holding, what the monitor
saw, and how many recorded samples were lost.

Faults act from a moment of the session: the F/T faults 1.5 s into the demonstration or
0.5 s into the insertion, the camera and pedal faults from the start, the recording faults
in a process of their own (`hrca.experiments.recording_faults`), the link faults 0.5 s into
an insertion through the real drivers on the protocol twin
(`hrca.experiments.protocol_faults`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hrca.assembly.skill import Skill
from hrca.cell.command_monitor import MonitoredRobot
from hrca.cell.devices import CellDevices
from hrca.cell.events import CycleSample, Event, EventBus, SessionEnded, StepChanged
from hrca.cell.twin.assembly import assemble_in_twin
from hrca.cell.twin.teaching import teach_in_twin
from hrca.errors import HrcaError
from hrca.experiments.fault_injection import FAULTS, Arming, inject
from hrca.experiments.protocol_faults import PROTOCOL_FAULTS, run_protocol_fault
from hrca.experiments.recording_faults import RECORDING_FAULTS, run_recording_fault
from hrca.jsonfile import write_json
from hrca.recording import PARTIAL_SUFFIX, read_demonstration
from hrca.sim.camera import SimRGBDCamera
from hrca.vision.pipeline import Detector

FORMAT = "hrca.experiment.faults"
#: When the F/T faults start: after this long in the step [s].
ARM_AFTER = {"teaching": 1.5, "insert": 0.5}
#: Scene seed of the assembly cases, scene and person of the teaching cases.
ASSEMBLY_SEED, TEACHING_SEED, PERSON = 1, 0, 100


PROTOCOL_SESSION = "assembly (protocol twin)"


def cases(protocol: bool = True) -> list[tuple[str, str]]:
    """(fault, session) of every case: each device fault in the sessions it can reach (the
    twin's teaching has no camera), the recording faults in teaching, and (with `protocol`)
    the link faults in an assembly through the real drivers on the protocol twin."""
    return (
        [
            (fault, session)
            for fault in FAULTS
            for session in ("teaching", "assembly")
            if not (fault.startswith("camera_") and session == "teaching")
        ]
        + [(fault, "teaching") for fault in RECORDING_FAULTS]
        + ([(fault, PROTOCOL_SESSION) for fault in PROTOCOL_FAULTS] if protocol else [])
    )


class _Watch:
    """Arms the fault at its moment, keeps the session's end, counts the fresh teaching
    cycles (the samples the demonstration file must hold)."""

    def __init__(self, fault: str) -> None:
        self.fault = fault
        self.arming = Arming(None if fault.startswith("ft_") else 0.0)
        self.message, self.success, self.step = "", False, ""
        self.samples, self._last = 0, float("-inf")

    def __call__(self, event: Event) -> None:
        if isinstance(event, StepChanged):
            self.step = event.step
            if event.step in ARM_AFTER and self.arming.time is None:
                self.arming.time = event.time + ARM_AFTER[event.step]
        elif isinstance(event, CycleSample) and self.step == "teaching":
            self.samples += event.state.time > self._last
            self._last = max(self._last, event.state.time)
        elif isinstance(event, SessionEnded):
            self.message, self.success = event.message, event.success


def run_case(
    fault: str,
    session: str,
    skill: Skill,
    detector: Detector,
    folder: Path,
    twin_config: Path | None = None,
) -> dict[str, Any]:
    """One session with `fault`; the row of results.json. The link faults need the protocol
    twin's cell file `twin_config` (configs/twin-cell.toml)."""
    if fault in RECORDING_FAULTS:
        return run_recording_fault(fault, folder)
    if fault in PROTOCOL_FAULTS:
        if twin_config is None:
            raise HrcaError(f"{fault} runs on the protocol twin: give its cell file")
        return run_protocol_fault(fault, skill, detector, folder, twin_config)
    watch = _Watch(fault)
    events = EventBus()
    events.subscribe(watch)
    monitors: list[MonitoredRobot] = []

    def wrap(devices: CellDevices) -> CellDevices:
        monitor = MonitoredRobot(devices.robot)
        monitors.append(monitor)
        return inject(replace(devices, robot=monitor), fault, watch.arming, _bar_mask(devices))

    out = folder / f"{fault}-{session}.h5"
    error, hold = None, None
    try:
        if session == "teaching":
            run = teach_in_twin(TEACHING_SEED, PERSON, out, events=events, wrap=wrap)
            succeeded = run.inserted and run.stop == "NONE"
        else:
            twin = assemble_in_twin(skill, ASSEMBLY_SEED, detector, events=events, wrap=wrap)
            succeeded = twin.outcome.success and twin.in_true_hole
            held = [r for r in twin.outcome.log if r.step == "hold"]
            hold = held[0].end - held[0].start if held else None
    except HrcaError as raised:
        error, succeeded = raised, False
    monitor = monitors[0] if monitors else None  # None: it failed before the session began
    return {
        "fault": fault,
        "session": session,
        "outcome": "success" if succeeded else "failed",
        "message": str(error) if error is not None else watch.message,
        "unsafe_commands": 0 if monitor is None else monitor.unsafe_commands,
        "max_tool_speed_mps": 0.0 if monitor is None else monitor.max_tool_speed_mps,
        "max_step_m": 0.0 if monitor is None else monitor.max_step_m,
        "samples_lost": _lost(out, watch.samples) if session == "teaching" else 0,
        "held": succeeded or monitor is None or monitor.holding,
        "hold_s": hold,
    }


def _lost(path: Path, acknowledged: int) -> int:
    """Samples the session recorded that the file does not hold (an unfinished recording
    is kept beside it, at its partial path)."""
    partial = path.with_name(path.name + PARTIAL_SUFFIX)
    found = path if path.exists() else partial
    if not found.exists():
        return acknowledged
    return max(0, acknowledged - len(read_demonstration(found)))


def _bar_mask(devices: CellDevices) -> Callable | None:
    """Where a twin frame loses its depth for ``camera_depth_holes``: every other 8 px square
    over the bar and its holes (from the twin's segmentation), as a depth camera loses it on
    a shiny part; None without a twin camera."""
    camera = devices.camera
    if not isinstance(camera, SimRGBDCamera):
        return None
    labels = camera.labels
    parts = [i for i, name in enumerate(labels.names) if name == "bar" or name.startswith("hole")]

    def mask(frame):
        segmentation = frame.extras["segmentation"]
        label = labels.geom_label[segmentation.clip(0)]
        on_bar = (segmentation >= 0) & np.isin(label, parts)
        rows, cols = np.indices(segmentation.shape)
        return on_bar & ((rows // 8 + cols // 8) % 2 == 0)

    return mask


def run_faults(
    skill: Skill,
    detector: Detector,
    selected: list[tuple[str, str]] | None = None,
    twin_config: Path | None = None,
) -> Iterator[dict[str, Any]]:
    """The rows of the `selected` cases (all by default; the link faults only with the
    protocol twin's cell file `twin_config`), one at a time."""
    with tempfile.TemporaryDirectory(prefix="hrca-faults-") as folder:
        for fault, session in selected or cases(twin_config is not None):
            yield run_case(fault, session, skill, detector, Path(folder), twin_config)


def faults_experiment(
    skill: Skill,
    detector: str,
    out: Path,
    selected: list[tuple[str, str]] | None = None,
    progress: Callable[[int, int], None] | None = None,
    twin_config: Path | None = None,
) -> list[dict[str, Any]]:
    """Run the `selected` cases (all by default: the link faults with `twin_config`) and
    write OUT/results.json and report.md."""
    from hrca.vision.pipeline import make_detector

    chosen = selected or cases(twin_config is not None)
    rows = []
    for row in run_faults(skill, make_detector(detector), chosen, twin_config):
        rows.append(row)
        if progress is not None:
            progress(len(rows), len(chosen))
    out.mkdir(parents=True, exist_ok=True)
    write_results(out / "results.json", rows, detector)
    (out / "report.md").write_text(report(rows), encoding="utf-8")
    return rows


def report(rows: list[dict[str, Any]]) -> str:
    """The cases as a Markdown table."""
    lines = [
        "| fault | session | outcome | held | unsafe commands | max tool speed [mm/s] "
        "| max step [mm] | samples lost | message |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        held = "—" if r["held"] is None else ("yes" if r["held"] else "**no**")
        lines.append(
            f"| {r['fault']} | {r['session']} | {r['outcome']} | {held} | "
            f"{r['unsafe_commands']} | {1e3 * r['max_tool_speed_mps']:.0f} | "
            f"{1e3 * r['max_step_m']:.2f} | {r['samples_lost']} | {r['message']} |"
        )
    unsafe = sum(r["unsafe_commands"] for r in rows)
    lost = sum(r["samples_lost"] for r in rows)
    lines.append(f"\n{len(rows)} cases: {unsafe} unsafe commands, {lost} samples lost.")
    return "\n".join(lines) + "\n"


def write_results(path: Path, rows: list[dict[str, Any]], detector: str) -> None:
    """results.json of the fault experiment (format `FORMAT`)."""
    write_json(
        path,
        {
            "format": FORMAT,
            "version": 1,
            "detector": detector,
            "faults": FAULTS | RECORDING_FAULTS | PROTOCOL_FAULTS,
            "cases": rows,
            "unsafe_commands": sum(r["unsafe_commands"] for r in rows),
            "samples_lost": sum(r["samples_lost"] for r in rows),
            "all_held": all(r["held"] for r in rows if r["held"] is not None),
        },
    )
