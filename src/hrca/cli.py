"""The `hrca` command line: the only place that prints, prompts or parses arguments."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from hrca import __version__
from hrca.errors import HrcaError

app = typer.Typer(
    help="hrca: human-robot collaborative assembly by imitation learning and force control.",
    no_args_is_help=True,
    add_completion=False,
)
console = Console()


def _version(value: bool) -> None:
    if value:
        console.print(f"hrca {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Show the version."),
    ] = False,
) -> None:
    """hrca: teach a cobot an insertion once, repeat it wherever the parts are."""


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for the skill file and the plot.")] = Path(
        "out"
    ),
    seed: Annotated[int, typer.Option(help="Seed of the demonstration and the goals.")] = 0,
    goals: Annotated[int, typer.Option(min=1, max=20, help="Number of new goals.")] = 5,
) -> None:
    """Learn a 6-DoF DMP from one demonstration and send it to new goals (writes a plot)."""
    from hrca.experiments.dmp_demo import run_dmp_demo

    try:
        with console.status("fitting the DMP and rolling it out"):
            report = run_dmp_demo(np.random.default_rng(seed), out, goals)
    except (HrcaError, OSError) as error:
        console.print(f"[red]error:[/red] {error}")
        raise typer.Exit(1) from error
    console.print(
        f"Reproduction of the demonstration: {report.reproduction_mm:.5f} mm, "
        f"{report.reproduction_deg:.6f}° RMSE"
    )
    table = Table(title="New goals: error at τ and at 1.25 τ (held)")
    for column in (
        "goal moved [mm]",
        "turned [°]",
        "at τ [mm]",
        "at τ [°]",
        "held [mm]",
        "held [°]",
    ):
        table.add_column(column, justify="right")
    for result in report.goals:
        table.add_row(
            f"{result.offset_mm:.1f}",
            f"{result.turn_deg:.1f}",
            f"{result.error_at_end_mm:.4f}",
            f"{result.error_at_end_deg:.5f}",
            f"{result.error_held_mm:.4f}",
            f"{result.error_held_deg:.5f}",
        )
    console.print(table)
    console.print(f"Skill written to {report.skill_path}, plot to {report.plot_path}")


@app.command()
def lasa(
    shapes: Annotated[
        list[str] | None, typer.Option("--shape", help="Shapes to fit (default: all 30).")
    ] = None,
    n_basis: Annotated[int, typer.Option(min=6, help="Basis functions per dimension.")] = 50,
) -> None:
    """Reproduction error of the position DMP on the LASA handwriting dataset."""
    from hrca.experiments.lasa import lasa_reproduction, lasa_shapes

    try:
        names = shapes or lasa_shapes()
        results = [lasa_reproduction(name, n_basis) for name in names]
    except HrcaError as error:
        console.print(f"[red]error:[/red] {error}")
        raise typer.Exit(1) from error
    table = Table(title=f"LASA, first demonstration of each shape, {n_basis} basis functions")
    for column in ("shape", "samples", "duration [s]", "RMSE [mm]", "max error [mm]"):
        table.add_column(column, justify="right")
    for result in results:
        table.add_row(
            result.shape,
            str(result.n_samples),
            f"{result.duration_s:.2f}",
            f"{result.rmse_mm:.4f}",
            f"{result.max_error_mm:.4f}",
        )
    console.print(table)
    console.print(
        f"Mean RMSE over {len(results)} shapes: {np.mean([r.rmse_mm for r in results]):.4f} mm"
    )
