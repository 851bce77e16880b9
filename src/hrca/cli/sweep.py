"""``hrca sweep``: a grid or random search over the twin's assembly parameters, each point a
set of trials, with progress, an ETA, and resume (docs/sweeps.md)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from hrca.cli.app import app, clean_errors, console
from hrca.cli.experiments import (
    AddressOption,
    EngineOption,
    WorkersOption,
    _skill,
    check_engine,
)


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


@app.command("sweep")
def sweep(
    param: Annotated[
        list[str] | None,
        typer.Option(
            help="NAME=V1,V2,... (a grid's values, or a random search's choices) or "
            "NAME=LOW:HIGH (a random search's range); repeatable. `--list` names them."
        ),
    ] = None,
    spec: Annotated[
        Path | None, typer.Option(help="A spec file (TOML or JSON) instead of --param.")
    ] = None,
    trials: Annotated[
        int | None, typer.Option(min=1, max=100000, help="Trials per point (default 20).")
    ] = None,
    random: Annotated[
        int | None, typer.Option(min=1, max=100000, help="A random search of N points.")
    ] = None,
    seed: Annotated[int | None, typer.Option(min=0, help="The random search's seed.")] = None,
    out: Annotated[Path, typer.Option(help="Folder for the sweep (resumed if it holds it).")] = (
        Path("out/sweep")
    ),
    skill_path: Annotated[
        Path | None, typer.Option("--skill", help="Skill file (default: teach one first).")
    ] = None,
    workers: WorkersOption = 1,
    engine: EngineOption = "process",
    address: AddressOption = None,
    list_: Annotated[bool, typer.Option("--list", help="List the parameters and stop.")] = False,
) -> None:
    """Sweep parameters of the assembly in the twin: success (Wilson 95 %), localisation and
    final error per point; the same scene seeds at every point."""
    from hrca.errors import InvalidInputError
    from hrca.experiments.sweep import PARAMETERS, SweepSpec, load_spec, parse_param, run_sweep

    if list_:
        for p in PARAMETERS.values():
            console.print(f"{p.name}: {p.help} (default {p.default})")
        return
    with clean_errors():
        if spec is not None:
            if param:
                raise InvalidInputError("give --spec or --param, not both")
            loaded = load_spec(spec)
            chosen = SweepSpec(
                loaded.parameters,
                trials or loaded.trials,
                random or loaded.random,
                loaded.seed if seed is None else seed,
            )
        else:
            if not param:
                raise InvalidInputError("give at least one --param NAME=VALUES (or --spec)")
            chosen = SweepSpec(dict(parse_param(p) for p in param), trials or 20, random, seed or 0)
        check_engine(engine, address)
        points = len(chosen.points())
        console.print(
            f"{points} points × {chosen.trials} trials = {points * chosen.trials} trials, "
            f"on {engine} ({workers} worker{'s' if workers > 1 else ''}"
            + (f" at {address}" if address else "")
            + f"); into {out}"
        )
        skill = _skill(skill_path, out)
        start = time.monotonic()
        last: list = []
        with console.status("starting") as status:

            def progress(p) -> None:
                last[:] = [p]
                ran = p.trials_done - p.resumed
                line = (
                    f"points {p.points_done}/{p.points_total}, "
                    f"trials {p.trials_done}/{p.trials_total}"
                )
                if p.resumed:
                    line += f" ({p.resumed} done before)"
                elapsed = time.monotonic() - start
                if ran:
                    rate = ran / elapsed
                    eta = (p.trials_total - p.trials_done) / rate
                    line += f", {60 * rate:.1f} trials/min, ETA {_duration(eta)}"
                status.update(line)

            results = run_sweep(skill, chosen, out, workers, engine, address, progress)
    console.print((out / "report.md").read_text(encoding="utf-8"))
    resumed = last[0].resumed if last else 0
    ran = sum(p["trials"] for p in results["points"]) - resumed
    console.print(
        f"{ran} trials run in {_duration(time.monotonic() - start)}"
        + (f" ({resumed} done before)" if resumed else "")
        + f". Written to {out}/results.json, report.md, trials.jsonl and sweep_<parameter>.png"
    )
