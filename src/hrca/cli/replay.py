"""`hrca replay`: a recorded demonstration or a learned skill replayed on the robot, safely
(checked before anything moves, eased in, stopped by the pedal), in the twin or on the real
cell."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hrca.cli.app import Backend, CellFile, app, clean_errors, console
from hrca.errors import HrcaError


@app.command()
def replay(
    path: Annotated[
        Path,
        typer.Argument(help="Demonstration (HDF5), skill (JSON), or an episode: DATASET:N."),
    ],
    backend: Backend = "sim",
    config: CellFile = None,
    seed: Annotated[int, typer.Option(min=0, help="Scene seed in the twin.")] = 0,
    speed: Annotated[
        float, typer.Option(min=0.0, max=1.0, help="Speed fraction f (0 < f ≤ 1): time × 1/f.")
    ] = 1.0,
    return_home: Annotated[
        bool,
        typer.Option(
            help="Go back to where the replay started after it (on the cell after a stop "
            "only once the pedal is pressed again)."
        ),
    ] = True,
    hole: Annotated[
        int | None,
        typer.Option(
            min=0, max=2, help="A skill's target hole (twin: default the scene's target)."
        ),
    ] = None,
    detector: Annotated[
        str, typer.Option(help="learned or classical: finds a skill's hole on the cell.")
    ] = "learned",
    allow_incomplete: Annotated[
        bool, typer.Option(help="Replay a recording that never finished (complete = 0).")
    ] = False,
) -> None:
    """Replay a demonstration's measured path (or a skill's plan to a hole) on the robot:
    checked first (workspace, distance to the start, speeds), eased in at ≤ 50 mm/s, the
    pedal stops it."""
    from hrca.cell.events import EventBus
    from hrca.cell.replay import ReplaySettings, aligned_error
    from hrca.cell.replay_path import resolve_source
    from hrca.cli.progress import print_event

    with clean_errors():
        if speed <= 0.0:
            raise HrcaError(f"--speed must be above 0 (at most 1), got {speed:g}")
        if backend not in ("sim", "melfa"):
            raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
        source = resolve_source(path)
        events = EventBus()
        events.subscribe(print_event)
        if backend == "melfa":
            from hrca.cell.config import load_cell_config
            from hrca.cell.replay import replay_on_cell
            from hrca.vision.pipeline import make_detector

            if config is None:
                raise HrcaError("--backend melfa needs --config cell.toml")
            cell = load_cell_config(config)
            settings = ReplaySettings(speed_fraction=speed, limits=cell.safety)
            outcome = replay_on_cell(
                cell,
                source,
                settings,
                hole,
                make_detector(detector) if hole is not None else None,
                events,
                return_home=return_home,
                allow_incomplete=allow_incomplete,
            )
        else:
            from hrca.cell.twin.replay import replay_in_twin

            with console.status("replaying in the twin"):
                outcome = replay_in_twin(
                    source,
                    seed,
                    ReplaySettings(speed_fraction=speed),
                    return_home,
                    hole,
                    events,
                    allow_incomplete=allow_incomplete,
                )
            error, lag = aligned_error(outcome)
            console.print(
                f"The tool followed {outcome.path.source} within {1e3 * error:.2f} mm, "
                f"{1e3 * lag:.0f} ms behind it (the servo's lag)"
            )
    home = "" if outcome.home_error is None else f"; home within {1e3 * outcome.home_error:.2f} mm"
    console.print(
        f"{'Replayed' if not outcome.stopped else 'Stopped'} at speed fraction {speed:g}: "
        f"{outcome.duration:.2f} s, tracking error {1e3 * outcome.tracking_error:.2f} mm "
        f"(commanded vs measured), peak {1e3 * outcome.peak_speed:.0f} mm/s, lead-in peak "
        f"{1e3 * outcome.ease_peak_speed:.0f} mm/s, peak force {outcome.peak_force:.1f} N{home}"
    )
    if outcome.stopped or not outcome.completed:
        raise typer.Exit(1)
