"""A bar that moves while the robot approaches it: the worker carries the stationary gripper
2–5 cm and turns it by up to 15° after the robot has set off, and the goal follows the hole
(`hrca.assembly.goal_tracking`). Each trial seed fixes the scene, the hole and the carry (its
distance, direction, turn, start and duration, from `Stream.CARRY`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hrca.assembly.goal_tracking import TrackingSettings
from hrca.assembly.search import SearchSettings
from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskSettings
from hrca.cell.events import CycleSample, EventBus, StepChanged
from hrca.cell.twin.assembly import assemble_in_twin
from hrca.geometry import Pose, quat_exp, quat_multiply
from hrca.jsonfile import write_json
from hrca.randomness import Stream, stream
from hrca.sim.carry import BarCarrier
from hrca.sim.cell import SimCell
from hrca.vision.pipeline import Detector

#: Scene seeds of the trials start here.
FIRST_SEED = 5000
#: The carries: distance [m], turn [deg], start after the approach began [s], duration [s].
DISTANCE = (0.02, 0.05)
TURN_DEG = 15.0
START = (0.5, 2.0)
DURATION = (1.0, 2.5)


def carry_of(seed: int, cell: SimCell) -> BarCarrier:
    """The carry of trial `seed` in `cell`, starting when the approach begins (`start` is
    shifted then): a random direction on the table, a turn about the vertical."""
    rng = stream(seed, Stream.CARRY)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    distance = rng.uniform(*DISTANCE)
    turn = np.radians(rng.uniform(-TURN_DEG, TURN_DEG))
    begin = cell.scene.T_base_fixture()
    end = Pose(
        begin.position + distance * np.array([np.cos(angle), np.sin(angle), 0.0]),
        quat_multiply(quat_exp([0.0, 0.0, 0.5 * turn]), begin.quaternion),
    )
    return BarCarrier(cell, end, rng.uniform(*START), rng.uniform(*DURATION))


def _trial(skill: Skill, detector: Detector, item: tuple) -> dict[str, Any]:
    seed, tracking = item
    carriers: list[BarCarrier] = []
    speeds: list[float] = []
    last: list[CycleSample] = []

    def scenario(cell: SimCell, events: EventBus) -> None:
        carrier = carry_of(seed, cell)
        carriers.append(carrier)

        def listen(event) -> None:
            if isinstance(event, StepChanged) and event.step == "insert":
                carrier.start += cell.time  # its start counts from the approach's
                carrier.attach()
            elif isinstance(event, CycleSample):
                if last and event.state.time > last[0].state.time:
                    moved = event.state.tool.position - last[0].state.tool.position
                    speeds.append(
                        float(np.linalg.norm(moved)) / (event.state.time - last[0].state.time)
                    )
                last[:] = [event]

        events.subscribe(listen)

    settings = TaskSettings(
        search=SearchSettings(), tracking=TrackingSettings() if tracking else None
    )
    run = assemble_in_twin(skill, seed, detector, settings=settings, scenario=scenario)
    carrier = carriers[0]
    tracker = run.outcome.tracker
    return {
        "seed": seed,
        "tracking": tracking,
        "success": run.outcome.success and run.in_true_hole,
        "reported_success": run.outcome.success,
        "message": run.outcome.message,
        "verified": run.outcome.verified,
        "carried_mm": 1e3 * float(np.linalg.norm(carrier.end.position - carrier.begin.position)),
        "turned_deg": float(np.degrees(carrier.end.distance(carrier.begin)[1])),
        "final_error_mm": None if run.final_error is None else 1e3 * run.final_error,
        "peak_bar_speed_mps": None if tracker is None else tracker.peak_bar_speed,
        "peak_command_speed_mps": _peak_speed(run.outcome.times, run.outcome.commanded),
        "peak_tool_speed_mps": max(speeds) if speeds else None,
        "peak_command_acceleration_mps2": _peak_acceleration(
            run.outcome.times, run.outcome.commanded
        ),
        "searched": run.outcome.search is not None,
    }


def _peak_speed(times: np.ndarray, positions: np.ndarray) -> float | None:
    """The fastest the commanded tool moved along the skill's movement [m/s] (positions
    (N, 3) [m] at times (N,) [s]; None for fewer than two)."""
    if len(times) < 2:
        return None
    return float(np.max(np.linalg.norm(np.diff(positions, axis=0), axis=1) / np.diff(times)))


def _peak_acceleration(times: np.ndarray, positions: np.ndarray) -> float | None:
    """The largest change of the commanded tool's velocity from one cycle to the next, per
    second [m/s²] (positions (N, 3) [m] at times (N,) [s]; None for fewer than three)."""
    if len(times) < 3:
        return None
    velocities = np.diff(positions, axis=0) / np.diff(times)[:, None]
    changes = np.linalg.norm(np.diff(velocities, axis=0), axis=1)
    return float(np.max(changes / np.diff(times)[1:]))


def moving_bar_experiment(
    skill: Skill,
    trials: int,
    out_dir: Path,
    detector: str = "classical",
    workers: int = 1,
    progress: Callable[[int, int], None] | None = None,
    engine: str = "process",
    address: str | None = None,
) -> dict[str, Any]:
    """`trials` carried bars, with the goal following the hole and (for comparison) with the
    hole localised once; writes DIR/results.json (format ``hrca.experiment.moving_bar``) and
    DIR/report.md.

    Parameters
    ----------
    skill : Skill
    trials : int
        Seeds FIRST_SEED on, each run with and without tracking.
    out_dir : pathlib.Path
    detector : str
    workers : int
    progress : callable, optional
        Called with (done, all).
    engine : str
        Where the trials run: ``"process"``, ``"ray"`` or ``"dask"``
        (`hrca.experiments.executor`).
    address : str, optional
        The Ray or Dask cluster to join (None: a local one).

    Returns
    -------
    dict
        The results.
    """
    from hrca.experiments.trials import run_trials

    out_dir.mkdir(parents=True, exist_ok=True)
    items = [
        (seed, tracking)
        for tracking in (True, False)
        for seed in range(FIRST_SEED, FIRST_SEED + trials)
    ]
    rows = list(
        run_trials(
            _trial,
            items,
            skill,
            detector,
            workers,
            progress=progress,
            engine=engine,
            address=address,
        )
    )
    results = {
        "format": "hrca.experiment.moving_bar",
        "version": 1,
        "detector": detector,
        "trials": trials,
        "per_trial": rows,
    }
    write_json(out_dir / "results.json", results)
    (out_dir / "report.md").write_text(report(results), encoding="utf-8")
    return results


def report(results: dict[str, Any]) -> str:
    """The Markdown report: success (the bolt let go in the true hole), the task's own word,
    final error and peak speeds, tracking against not."""
    lines = [
        "# A bar that moves during the approach",
        "",
        f"{results['trials']} trials (seeds {FIRST_SEED} on), the bar carried "
        f"{1e3 * DISTANCE[0]:g}–{1e3 * DISTANCE[1]:g} mm and turned by up to {TURN_DEG:g}° "
        f"over {DURATION[0]:g}–{DURATION[1]:g} s, starting {START[0]:g}–{START[1]:g} s after "
        f"the robot set off; the {results['detector']} detector; the search on.",
        "",
        "| goal | in the true hole | task said done | final error median / max [mm] | "
        "peak bar speed [m/s] | approach's peak commanded speed [m/s] and acceleration [m/s²] "
        "| peak tool speed [m/s] |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for tracking in (True, False):
        rows = [r for r in results["per_trial"] if r["tracking"] == tracking]
        if not rows:
            continue
        finals = [r["final_error_mm"] for r in rows if r["success"] and r["final_error_mm"]]
        bars = [r["peak_bar_speed_mps"] for r in rows if r["peak_bar_speed_mps"] is not None]
        commands = [r["peak_command_speed_mps"] for r in rows if r["peak_command_speed_mps"]]
        final = f"{np.median(finals):.2f} / {max(finals):.2f}" if finals else "—"
        bar = f"{max(bars):.3f}" if bars else "—"
        accelerations = [
            r["peak_command_acceleration_mps2"]
            for r in rows
            if r["peak_command_acceleration_mps2"] is not None
        ]
        command = f"{max(commands):.3f}" if commands else "—"
        if accelerations:
            command += f", {max(accelerations):.2f}"
        tools = [r["peak_tool_speed_mps"] for r in rows if r["peak_tool_speed_mps"]]
        tool = f"{max(tools):.3f}" if tools else "—"
        name = "follows the hole" if tracking else "seen once"
        successes = sum(r["success"] for r in rows)
        reported = sum(r["reported_success"] for r in rows)
        n = len(rows)
        lines.append(
            f"| {name} | {successes}/{n} | {reported}/{n} | {final} | {bar} | {command} | {tool} |"
        )
    failures = [r for r in results["per_trial"] if not r["success"] and r["tracking"]]
    lines += [
        "",
        "Success: the bolt let go in the true hole (tip ≥ 10 mm below its opening, within 1 mm "
        "of its axis). Seen once, the bolt goes down where the bar no longer is; the look "
        "after the insertion catches it where it sees the target hole or two holes of the "
        "bar; where it sees less (the arm over the bar) the task cannot tell, and says done.",
    ]
    if failures:
        lines += ["", "Failures while following:", ""]
        lines += [f"- seed {r['seed']}: {r['message']}" for r in failures]
    return "\n".join(lines) + "\n"
