"""Replay in the twin: a demonstration or a skill replayed through the same `ReplaySession`
as on the real cell, in the scene of a seed (a demonstration taught in the twin's scene S
goes back into the same hole of the same bar when replayed in scene S)."""

from __future__ import annotations

from collections.abc import Callable

from hrca.assembly.skill import Skill
from hrca.cell.events import EventBus
from hrca.cell.replay import ReplayOutcome, ReplaySession, ReplaySettings
from hrca.cell.replay_path import Source, source_path
from hrca.cell.twin.devices import twin_devices
from hrca.control.motion import move_to
from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.sim.cell import SimCell

#: Speed of the move to `start` before a replay [m/s] (setting the scene, not the replay).
SETUP_SPEED = 0.1


def replay_in_twin(
    source: Source,
    seed: int = 0,
    settings: ReplaySettings | None = None,
    return_home: bool = False,
    hole: int | None = None,
    events: EventBus | None = None,
    stop: object | None = None,
    start: Pose | None = None,
    scenario: Callable[[SimCell, ReplaySession], None] | None = None,
    allow_incomplete: bool = False,
) -> ReplayOutcome:
    """Replay `source` in the scene of `seed` (`SimCell.from_seed`; the sensor's noise from
    the seed's stream), through a `ReplaySession` publishing on `events`.

    A skill is planned to hole `hole` of the scene's bar as it truly is (None: the scene's
    target hole; the twin's ground truth stands in for the camera); a demonstration replays
    its recorded path. With `return_home` the arm goes back to where the replay started
    after the run, and after a stop too (in the twin no one needs to confirm it). `start`
    moves the arm there first (a straight line at `SETUP_SPEED`), so the replay starts from
    elsewhere; `scenario(cell, session)` is called
    before the session runs (e.g. to schedule a pedal press on the twin's pedal).

    Raises
    ------
    ReplayRefusedError
        If a check refuses the replay (nothing moved).
    InvalidInputError
        If a hole is given for a demonstration.
    """
    if hole is not None and not isinstance(source, Skill):
        raise InvalidInputError(
            "a demonstration replays the path it recorded; a hole applies to a skill only"
        )
    cell = SimCell.from_seed(seed)
    devices = twin_devices(cell, seed, camera=False)
    with devices:
        cell.advance(0.1)  # the sensor's first samples (its tare needs them)
        robot = devices.robot
        if start is not None:
            move_to(robot, start, speed=SETUP_SPEED, settle=0.1)
        T_base_hole = None
        if isinstance(source, Skill):
            holes = cell.scene.hole_poses()
            index = cell.scene.target_hole if hole is None else hole
            if not 0 <= index < len(holes):
                raise InvalidInputError(f"hole must be 0 to {len(holes) - 1}, got {index}")
            T_base_hole = holes[index]
        path = source_path(source, robot.state().tool, robot.period, T_base_hole, allow_incomplete)
        session = ReplaySession(devices, path, settings, events, stop)
        if scenario is not None:
            scenario(cell, session)
        outcome = session.run(return_home)
        if return_home and outcome.stopped:
            outcome = session.return_home()
        return outcome
