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


sim_app = typer.Typer(help="The MuJoCo twin of the cell.", no_args_is_help=True)
app.add_typer(sim_app, name="sim")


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
    from hrca.sim.camera import D435_NOISE
    from hrca.sim.view import export_view

    try:
        with console.status("rendering the cell"):
            report = export_view(seed, out, D435_NOISE if noise else None)
    except (HrcaError, OSError) as error:
        console.print(f"[red]error:[/red] {error}")
        raise typer.Exit(1) from error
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


def _teach_on_cell(config_path: Path, out: Path) -> None:
    """Teach on the real cell of `config_path`: pedal to start (hands off), pedal to end."""
    from hrca.geometry import Pose
    from hrca.hardware.cell_config import build_controller, build_devices, load_cell_config
    from hrca.teaching_session import record_with_pedal

    config = load_cell_config(config_path)
    devices = build_devices(config)
    if devices.pedal is None:
        raise HrcaError(f"{config_path}: teaching on the cell needs a [pedal]")
    controller = build_controller(config)
    idle = Pose([0.5, 0.0, 0.5])  # compile the KTC's core before the robot link opens
    controller.reset(idle)
    controller.step(idle, np.zeros(6), 0.0, False)
    with devices.robot, devices.sensor, devices.pedal:
        controller.reset(devices.robot.state().tool)
        console.print("Hands off the tool, then press the pedal to start; press it again to end.")
        outcome = record_with_pedal(
            devices.robot,
            devices.sensor,
            devices.pedal,
            controller,
            out,
            f"MELFA ({config.robot.controller.name} controller at {config.robot.host})",
        )
    console.print(
        f"Recorded {outcome.cycles} cycles ({outcome.duration:.1f} s), stop: "
        f"{outcome.stop.name or 'NONE'}. Written to {out}"
    )


@app.command()
def teach(
    out: Annotated[Path, typer.Option(help="Demonstration file to write (HDF5).")],
    controller: Annotated[
        str, typer.Option(help="ktc (admittance) or native (teach mode; sim only).")
    ] = "ktc",
    backend: Annotated[
        str, typer.Option(help="sim (the MuJoCo twin) or melfa (the real cell).")
    ] = "sim",
    config: Annotated[
        Path | None, typer.Option(help="Cell file (TOML) for --backend melfa.")
    ] = None,
    seed: Annotated[int, typer.Option(help="Scene seed (bar placement).")] = 0,
    person: Annotated[int, typer.Option(help="Seed of the simulated person.")] = 1,
) -> None:
    """Record one demonstration of the insertion: in the twin the simulated person pushes; on
    the real cell a person does, between two pedal presses."""
    from hrca.experiments.ktc import measures
    from hrca.experiments.ktc import teach as record_demonstration

    try:
        if backend == "melfa":
            if config is None or controller != "ktc":
                raise HrcaError("--backend melfa needs --config cell.toml and --controller ktc")
            _teach_on_cell(config, out)
            return
        if backend != "sim":
            raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
        with console.status(f"teaching with {controller}"):
            run = record_demonstration(controller, seed, person, out)
    except (HrcaError, OSError) as error:
        console.print(f"[red]error:[/red] {error}")
        raise typer.Exit(1) from error
    figures = measures(run)
    console.print(
        f"{'Inserted' if run.inserted else 'Not inserted'} after {figures['time_s']:.2f} s; "
        f"peak hand force {figures['peak_force_n']:.1f} N, jerk norm {figures['jerk_norm']:.2f} "
        f"m/s³; stop: {run.stop}. Written to {out}"
    )


@app.command()
def check(
    config: Annotated[Path, typer.Option(help="Cell file (TOML).")],
) -> None:
    """Connect to each device of a real cell in turn and report what works."""
    from hrca.hardware.cell_config import load_cell_config
    from hrca.hardware.check import check_cell

    try:
        reports = check_cell(load_cell_config(config))
    except HrcaError as error:
        console.print(f"[red]error:[/red] {error}")
        raise typer.Exit(1) from error
    table = Table(title=f"Devices of {config}")
    for column in ("device", "ok", "message", "figures"):
        table.add_column(column)
    for report in reports:
        figures = ", ".join(f"{k} {v:.4g}" for k, v in report.figures.items())
        table.add_row(report.name, "yes" if report.ok else "[red]no[/red]", report.message, figures)
    console.print(table)
    if not all(report.ok for report in reports):
        raise typer.Exit(1)


experiment_app = typer.Typer(help="The paper's experiments.", no_args_is_help=True)
app.add_typer(experiment_app, name="experiment")


@experiment_app.command("ktc")
def experiment_ktc(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/ktc"),
    demos: Annotated[int, typer.Option(min=1, max=50, help="Demonstrations per controller.")] = 5,
    seed: Annotated[int, typer.Option(help="Scene seed.")] = 0,
) -> None:
    """Tables I and II: teaching time, jerk and hand force, KTC against the native teach mode."""
    from hrca.experiments.ktc import teaching_experiment

    with console.status("teaching") as status:
        results = teaching_experiment(
            demos, out, seed, lambda c, i: status.update(f"{c}: demonstration {i + 1} done")
        )
    table = Table(title=f"{demos} demonstrations per controller (simulated person)")
    for column in ("measure", "KTC", "native"):
        table.add_column(column, justify="right")
    for key in ("time_s", "jerk_norm", "max_jerk", "peak_force_n"):
        ktc, native = results["ktc"][key], results["native"][key]
        table.add_row(
            key,
            f"{ktc['mean']:.2f} ± {ktc['std']:.2f}",
            f"{native['mean']:.2f} ± {native['std']:.2f}",
        )
    table.add_row(
        "inserted",
        f"{results['ktc']['success']}/{demos}",
        f"{results['native']['success']}/{demos}",
    )
    console.print(table)
    console.print(f"Written to {out}/results.json, report.md and ktc_forces.png")


@experiment_app.command("writing")
def experiment_writing(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/writing"),
    word: Annotated[str, typer.Option(help="The word to write (letters: a c h l o r).")] = "hrca",
    force: Annotated[float, typer.Option(help="Force pressing the tip on the board [N].")] = 5.0,
) -> None:
    """The paper's contact-rich example: write a word on a whiteboard, z under force control."""
    from hrca.experiments.writing import writing_experiment

    try:
        with console.status(f"writing '{word}'"):
            results = writing_experiment(out, word, force)
    except (HrcaError, OSError) as error:
        console.print(f"[red]error:[/red] {error}")
        raise typer.Exit(1) from error
    f, e = results["contact_force_n"], results["trace_error_mm"]
    console.print(
        f"Board force {f['mean']:.2f} ± {f['std']:.2f} N (set {force:.1f} N), in contact "
        f"{100 * results['in_contact']:.0f} % of the time, trace off the letters by "
        f"{e['median']:.2f} mm (median). Written to {out}/strokes.png, force.png, "
        "results.json and report.md"
    )
