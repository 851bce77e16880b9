"""Teaching in the twin: the simulated teacher (`hrca.sim.teacher`) hand-guides the robot with
the KTC through a `TeachingSession`, as a person does on the real cell, and presses the pedal
when the bolt is in."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hrca.assembly.skill import Skill
from hrca.cell.calibration import session_record
from hrca.cell.devices import Wrap, build_controller
from hrca.cell.events import EventBus
from hrca.cell.teaching import TeachingSession
from hrca.cell.twin.devices import calibrate_tool_load, twin_devices
from hrca.control.admittance import KTCGains, KTCStep
from hrca.devices import RobotState, Wrench
from hrca.errors import HrcaError
from hrca.randomness import Stream, stream
from hrca.recording import read_demonstration
from hrca.sim.cell import SimCell
from hrca.sim.pedal import SimStepSignal
from hrca.sim.teacher import SimulatedTeacher, TeacherParams

#: The robot as the twin's demonstration files name it.
TWIN_ROBOT = "MELFA RV-5AS-D (MuJoCo twin)"


@dataclass(frozen=True)
class DemonstrationRun:
    """One teaching run in the twin, from the first motion on.

    Parameters
    ----------
    controller : str
        ``"ktc"`` or ``"native"``.
    times : ndarray, shape (N,)
        [s].
    positions : ndarray, shape (N, 3)
        Tool positions [m], base frame.
    hand_forces : ndarray, shape (N, 3)
        The hand's force on the tool [N], base frame.
    inserted : bool
        Whether the bolt ended in the hole.
    stop : str
        The KTC's stop reason (``"NONE"``).
    person : (float, float)
        The person's draws: reaction delay [s], tremor frequency [Hz].
    guided : (float, float)
        When the person took the tool and when they let go of it [s].
    """

    controller: str
    times: NDArray
    positions: NDArray
    hand_forces: NDArray
    inserted: bool
    stop: str
    person: tuple[float, float] = (0.0, 0.0)
    guided: tuple[float, float] = (0.0, 0.0)

    @property
    def duration(self) -> float:
        """Demonstration time [s]: from the first motion to the end of the insertion."""
        return float(self.times[-1] - self.times[0])


def first_motion(positions: NDArray, threshold: float = 0.001) -> int:
    """Index of the sample before the first one more than `threshold` [m] from the first
    (0 if the tool never moves that far)."""
    moved = np.linalg.norm(positions - positions[0], axis=1) > threshold
    return max(0, int(np.argmax(moved)) - 1) if moved.any() else 0


def teach_in_twin(
    scene_seed: int,
    person_seed: int,
    out: Path | None = None,
    max_duration: float = 60.0,
    teacher: TeacherParams | None = None,
    events: EventBus | None = None,
    scenario: Callable[[SimCell, EventBus], None] | None = None,
    wrap: Wrap | None = None,
    idle: tuple[float, float] = (0.0, 0.0),
    gains: KTCGains | None = None,
) -> DemonstrationRun:
    """One demonstration of the insertion into the target hole of scene `scene_seed` by the
    simulated teacher of `person_seed` (its draws and the sensor's noise from that seed's own
    streams), with the KTC, through a `TeachingSession` publishing on `events` (a new bus by
    default); recorded to `out` (HDF5) if given.

    The tool's load is calibrated first; the teacher presses the pedal to start (hands off)
    and again when the bolt is in. `scenario(cell, events)` is called before the session
    starts, with the cell and the session's bus (e.g. `RerunRecorder.attach_twin`); `wrap`
    puts something between the session and the twin's devices (e.g. a command monitor,
    injected faults; the teacher still pushes and presses on the twin's own). `idle` [s]:
    how long the teacher keeps their hands off the tool after the start press, and after the
    bolt is in before pressing again (an idle start and end, as people leave them). `gains`:
    the KTC's (the defaults where None).
    """
    cell = SimCell.from_seed(scene_seed)
    hole = cell.scene.hole_poses()[cell.scene.target_hole]
    devices = twin_devices(cell, person_seed, camera=False)
    times, positions, forces = [], [], []
    with devices:
        cell.advance(0.1)
        load = calibrate_tool_load(devices.robot, devices.sensor)
        controller = build_controller(devices, gains, tool=load)
        hand = SimulatedTeacher(
            cell, devices.robot.state().tool, hole, stream(person_seed, Stream.PERSON), teacher
        )
        pedal = devices.pedal
        assert isinstance(pedal, SimStepSignal)

        start: float | None = None
        let_go: float | None = None

        def guide(state: RobotState, wrench: Wrench, step: KTCStep) -> None:
            nonlocal start, let_go
            start = state.time if start is None else start
            if state.time - start < idle[0]:
                hand.rest()
            elif let_go is None:
                hand.update()
                if hand.done:
                    let_go = state.time
                    if idle[1] > 0.0:
                        hand.release()
            times.append(state.time)
            positions.append(state.tool.position.copy())
            forces.append(hand.hand_force())
            if let_go is not None and state.time - let_go >= idle[1]:
                pedal.press()

        session = TeachingSession(
            devices if wrap is None else wrap(devices),
            controller,
            out,
            TWIN_ROBOT,
            events,
            max_duration=max_duration,
            on_cycle=guide,
            calibration=session_record(None, load, "measured in the twin before teaching"),
        )
        if scenario is not None:
            scenario(cell, session.events)
        pedal.press()  # hands off: start
        outcome = session.run([hole])
        hand.release()
    moving = first_motion(np.array(positions))
    return DemonstrationRun(
        "ktc",
        np.array(times)[moving:],
        np.array(positions)[moving:],
        np.array(forces)[moving:],
        hand.done,
        outcome.stop.name or "NONE",
        (hand.delay, hand.tremor_frequency),
        (
            np.nan if start is None else start + idle[0],
            np.nan if let_go is None else let_go,
        ),
    )


def demonstrate_and_learn(
    out_dir: Path,
    scene_seed: int = 0,
    person_seed: int = 100,
    scenario: Callable[[SimCell, EventBus], None] | None = None,
) -> Skill:
    """Teach the insertion once in the twin (`teach_in_twin`, with `scenario`), record it to
    DIR/demo.h5, learn the skill and save it to DIR/skill.json.

    Raises
    ------
    HrcaError
        If the demonstration did not end with the bolt inserted.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    run = teach_in_twin(scene_seed, person_seed, out_dir / "demo.h5", scenario=scenario)
    if not run.inserted:
        raise HrcaError(f"the demonstration did not end inserted (stop: {run.stop})")
    skill = Skill.from_demonstration(
        read_demonstration(out_dir / "demo.h5"), source={"file": "demo.h5"}
    )
    skill.save(out_dir / "skill.json")
    return skill
