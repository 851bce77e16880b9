"""The library's demos and the twin's view: ``hrca dmp-demo``, ``hrca lasa``, ``hrca sim view``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.table import Table

from hrca.cli.app import app, clean_errors, console, print_error, sim_app
from hrca.errors import HrcaError


@app.command("dmp-demo")
def dmp_demo(
    out: Annotated[Path, typer.Option(help="Folder for the skill file and the plot.")] = Path(
        "out"
    ),
    seed: Annotated[int, typer.Option(min=0, help="Seed of the demonstration and the goals.")] = 0,
    goals: Annotated[int, typer.Option(min=1, max=20, help="Number of new goals.")] = 5,
) -> None:
    """Learn a 6-DoF DMP from one demonstration and send it to new goals (writes a plot)."""
    from hrca.experiments.dmp_demo import run_dmp_demo

    with clean_errors(), console.status("fitting the DMP and rolling it out"):
        report = run_dmp_demo(seed, out, goals)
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
        print_error(error)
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


@sim_app.command("view")
def sim_view(
    seed: Annotated[int, typer.Option(min=0, help="Seed of the scene and the depth noise.")] = 0,
    out: Annotated[
        Path,
        typer.Option(help="Folder for color.png, depth.png, segmentation.png, camera.json."),
    ] = Path("out"),
    noise: Annotated[
        bool, typer.Option("--noise/--no-noise", help="Depth errors of a RealSense D435.")
    ] = True,
) -> None:
    """Render one RGB-D frame of a randomised scene, with ground-truth segmentation and hole
    poses."""
    from hrca.sim.depth_noise import D435_NOISE
    from hrca.sim.view import export_view

    with clean_errors(), console.status("rendering the cell"):
        report = export_view(seed, out, D435_NOISE if noise else None)
    k = report.frame.intrinsics
    console.print(
        f"Scene {seed}: target hole {report.scene.target_hole}; {k.width} × {k.height} px, "
        f"fx = {k.fx:.1f} px, {100 * report.valid_fraction:.1f} % of pixels with depth"
    )
    table = Table(title="Hole poses (ground truth, base frame)")
    for column in ("hole", "x [mm]", "y [mm]", "z [mm]"):
        table.add_column(column, justify="right")
    for i, pose in enumerate(report.scene.hole_poses()):
        x, y, z = 1000 * pose.position
        table.add_row(f"{i}", f"{x:.1f}", f"{y:.1f}", f"{z:.1f}")
    console.print(table)
    for path in (report.color_path, report.depth_path, report.segmentation_path):
        console.print(f"Wrote {path}")
    console.print(f"Wrote {report.camera_path}")
