"""The `hrca` command line: the only place that prints, prompts or parses arguments."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.table import Table
from rich.text import Text

from hrca import __version__
from hrca.errors import HrcaError, InvalidInputError
from hrca.validation import float_in

#: The options every command that can drive the real cell takes.
Backend = Annotated[str, typer.Option(help="sim (the MuJoCo twin) or melfa (the real cell).")]
CellFile = Annotated[Path | None, typer.Option(help="Cell file (TOML) for --backend melfa.")]

app = typer.Typer(
    help="hrca: human-robot collaborative assembly by imitation learning and force control.",
    no_args_is_help=True,
    add_completion=False,
)
#: Text goes out as it is, never read as Rich markup (a path like run[abc]/demo.h5, a message
#: naming a [pedal] section); styles come as `Text` spans.
console = Console(markup=False)


def _error(error: BaseException) -> None:
    """Print one red-labelled error line (not wrapped, so that it stays one line)."""
    console.print(Text.assemble(("error:", "red"), " ", str(error)), soft_wrap=True)


@contextlib.contextmanager
def _clean_errors() -> Iterator[None]:
    """Turn hrca's errors and file errors into one red line and exit status 1."""
    try:
        yield
    except (HrcaError, OSError) as error:
        _error(error)
        raise typer.Exit(1) from error


class _ConsoleLog(logging.Handler):
    """Warnings logged while a command runs, as ``warning: …`` lines on the console (between
    its tables and progress displays, not through them behind Rich's back)."""

    def emit(self, record: logging.LogRecord) -> None:
        label = (f"{record.levelname.lower()}:", "yellow")
        console.print(Text.assemble(label, " ", record.getMessage()), soft_wrap=True)


def _checked(check: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """A typer callback running a library check, its InvalidInputError as a usage error."""

    def callback(value: Any) -> Any:
        try:
            return check(value)
        except InvalidInputError as error:
            raise typer.BadParameter(str(error)) from error

    return callback


def _duration(value: float) -> float:
    from hrca.experiments.tracking import MAX_DURATION

    return float_in("duration [s]", value, 0.0, MAX_DURATION, low_open=True)


def _score(value: float) -> float:
    return float_in("score threshold", value, 0.0, 1.0)


def _version(value: bool) -> None:
    if value:
        console.print(f"hrca {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    context: typer.Context,
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Show the version."),
    ] = False,
) -> None:
    """hrca: teach a cobot an insertion once, repeat it wherever the parts are."""
    handler, root = _ConsoleLog(logging.WARNING), logging.getLogger()
    root.addHandler(handler)
    context.call_on_close(lambda: root.removeHandler(handler))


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

    with _clean_errors(), console.status("fitting the DMP and rolling it out"):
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


def _twin_table(title: str, runs) -> Table:
    table = Table(title=title)
    table.caption = "found: hole localisation error; final: tip off the goal; held: bolt moved"
    for column in ("run", "hole", "yaw °", "found mm", "final mm", "held mm", "outcome"):
        table.add_column(column, justify="right")
    for i, run in enumerate(runs):
        out = run.outcome

        def mm(value):
            return "—" if value is None else f"{1000 * value:.3f}"

        table.add_row(
            str(i),
            "—" if out.hole is None else str(out.hole),
            f"{run.bar_yaw_deg:.1f}",
            mm(run.localization_error),
            mm(run.final_error),
            mm(out.hold_displacement),
            Text("done", style="green") if out.success else Text(out.message, style="red"),
        )
    return table


@app.command()
def demo(
    out: Annotated[Path, typer.Option(help="Folder for the demonstration, skill and runs.")] = Path(
        "out"
    ),
    runs: Annotated[int, typer.Option(min=1, max=50, help="Assembly runs after teaching.")] = 3,
    detector: Annotated[
        str, typer.Option(help="learned (shipped model) or classical.")
    ] = "learned",
    seed: Annotated[int, typer.Option(min=0, help="First scene seed of the runs.")] = 1,
) -> None:
    """The whole story in the twin: teach once with the KTC, learn the skill, then assemble
    with the bar placed at random and a random hole, the camera and the pedal in the loop."""
    from hrca.assembly.run_folder import write_run
    from hrca.assembly.twin import assemble_in_twin
    from hrca.experiments.generalization import demonstrate_and_learn
    from hrca.vision.pipeline import make_detector

    with _clean_errors():
        with console.status("1/3 teaching: the simulated worker guides the robot (KTC)"):
            skill = demonstrate_and_learn(out)
        console.print(
            f"Taught and learned: {skill.source['duration_s']:.1f} s demonstration → "
            f"{out / 'skill.json'}"
        )
        with console.status("2/3 loading the hole detector"):
            find_holes = make_detector(detector)
        done = []
        with console.status("3/3 assembling") as status:
            for i in range(runs):
                status.update(f"3/3 assembling: run {i + 1} of {runs}")
                run = assemble_in_twin(skill, seed + i, find_holes)
                write_run(out / f"run_{i}", run.outcome, {"scene_seed": run.seed})
                done.append(run)
    console.print(_twin_table(f"{runs} assemblies in the twin ({detector} detector)", done))
    ok = sum(run.outcome.success for run in done)
    console.print(f"{ok}/{runs} assembled. Run folders: {out}/run_*/ (run.json, insertion.png)")


@app.command()
def learn(
    demonstration: Annotated[Path, typer.Argument(help="Demonstration file (HDF5).")],
    out: Annotated[Path, typer.Option(help="Skill file to write (JSON).")] = Path("skill.json"),
    n_basis: Annotated[int, typer.Option(min=6, help="Basis functions per dimension.")] = 60,
    allow_incomplete: Annotated[
        bool,
        typer.Option(help="Learn from a recording that never finished (complete = 0)."),
    ] = False,
) -> None:
    """Learn the insertion skill (pose DMP in the hole's frame) from one demonstration."""
    from hrca.assembly.skill import Skill
    from hrca.files import refuse_same_file
    from hrca.recording import read_demonstration

    with _clean_errors():
        refuse_same_file(out, demonstration, "the demonstration")
        demo = read_demonstration(demonstration)
        skill = Skill.from_demonstration(
            demo, n_basis, {"file": str(demonstration)}, allow_incomplete
        )
        skill.save(out)
    seconds = float(demo.times[-1] - demo.times[0])
    console.print(
        f"Learned from {demonstration}: {len(demo)} samples ({seconds:.1f} s) in the file, "
        f"{skill.source['samples']} kept after trimming the rests at both ends "
        f"({skill.source['duration_s']:.1f} s of motion). Skill: {out}"
    )


def _assemble_on_cell(config_path: Path, skill, target: int | None, find_holes):
    """One assembly on the real cell of `config_path`; returns the task's outcome."""
    import contextlib

    from hrca.assembly.task import AssemblyTask
    from hrca.hardware.cell_config import build_devices, build_gripper, load_cell_config

    config = load_cell_config(config_path)
    devices = build_devices(config)
    if devices.camera is None or devices.pedal is None:
        raise HrcaError(f"{config_path}: assembling needs a [camera] and a [pedal]")
    with contextlib.ExitStack() as stack:
        for device in (devices.robot, devices.sensor, devices.camera, devices.pedal):
            stack.enter_context(device)
        gripper = build_gripper(config, devices.robot)
        if gripper is not None:
            stack.enter_context(gripper)

        def announce(step) -> None:
            prompts = {
                "wait_for_bar": "Place the bar in the stationary gripper, then press the pedal.",
                "hold": "Add the second bar and the nut, then press the pedal.",
            }
            if step.value in prompts:
                console.print(prompts[step.value])

        task = AssemblyTask(
            devices.robot,
            devices.sensor,
            devices.camera,
            devices.pedal,
            find_holes,
            skill,
            gripper,
            on_step=announce,
        )
        return task.run(target, np.random.default_rng())


@app.command()
def assemble(
    skill_path: Annotated[Path, typer.Option("--skill", help="Skill file (JSON).")],
    hole: Annotated[str, typer.Option(help="Target hole: 0, 1, 2 or random.")] = "random",
    backend: Backend = "sim",
    config: CellFile = None,
    seed: Annotated[int, typer.Option(min=0, help="Scene seed (bar placement) in the twin.")] = 1,
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "learned",
    out: Annotated[Path, typer.Option(help="Run folder.")] = Path("out/assembly"),
) -> None:
    """One assembly: pedal, localise, insert, hold, release."""
    from hrca.assembly.run_folder import write_run
    from hrca.assembly.skill import Skill
    from hrca.assembly.twin import assemble_in_twin
    from hrca.vision.pipeline import make_detector

    with _clean_errors():
        if backend not in ("sim", "melfa"):
            raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
        if backend == "melfa" and config is None:
            raise HrcaError("--backend melfa needs --config cell.toml")
        if hole != "random" and hole not in ("0", "1", "2"):
            raise HrcaError(f"hole must be 0, 1, 2 or random, got {hole!r}")
        skill = Skill.load(skill_path)
        target = None if hole == "random" else int(hole)
        find_holes = make_detector(detector)
        if backend == "melfa":
            assert config is not None
            outcome = _assemble_on_cell(config, skill, target, find_holes)
            write_run(out, outcome, {"cell": str(config)})
            console.print(f"{outcome.message}. Run folder: {out}")
            if not outcome.success:
                raise typer.Exit(1)
            return
        with console.status("assembling"):
            run = assemble_in_twin(skill, seed, find_holes, target)
        write_run(out, run.outcome, {"scene_seed": seed})
    console.print(_twin_table("Assembly in the twin", [run]))
    console.print(f"Run folder: {out}")
    if not run.outcome.success:
        raise typer.Exit(1)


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
        _error(error)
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
    from hrca.sim.depth_noise import D435_NOISE
    from hrca.sim.view import export_view

    with _clean_errors(), console.status("rendering the cell"):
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
    holes = []
    if devices.camera is not None:
        from hrca.vision.pipeline import make_detector

        with devices.camera:
            found = make_detector("learned")(devices.camera.capture())
        holes = [h.T_base_hole for h in found.holes if h.T_base_hole is not None]
        console.print(f"{len(holes)} holes found before teaching.")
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
            holes,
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
    backend: Backend = "sim",
    config: CellFile = None,
    seed: Annotated[int, typer.Option(min=0, help="Scene seed (bar placement).")] = 0,
    person: Annotated[int, typer.Option(min=0, help="Seed of the simulated person.")] = 1,
) -> None:
    """Record one demonstration of the insertion: in the twin the simulated person pushes; on
    the real cell a person does, between two pedal presses."""
    from hrca.experiments.ktc import measures
    from hrca.experiments.ktc import teach as record_demonstration

    with _clean_errors():
        if backend == "melfa":
            if config is None or controller != "ktc":
                raise HrcaError("--backend melfa needs --config cell.toml and --controller ktc")
            _teach_on_cell(config, out)
            return
        if backend != "sim":
            raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
        with console.status(f"teaching with {controller}"):
            run = record_demonstration(controller, seed, person, out)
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
        _error(error)
        raise typer.Exit(1) from error
    table = Table(title=f"Devices of {config}")
    table.add_column("device")
    table.add_column("ok")
    for column in ("message", "figures"):  # paths and addresses folded, never cut
        table.add_column(column, overflow="fold")
    for report in reports:
        figures = ", ".join(f"{k} {v:.4g}" for k, v in report.figures.items())
        ok = Text("yes") if report.ok else Text("no", style="red")
        table.add_row(report.name, ok, report.message, figures)
    console.print(table)
    if not all(report.ok for report in reports):
        raise typer.Exit(1)


experiment_app = typer.Typer(help="The paper's experiments.", no_args_is_help=True)
app.add_typer(experiment_app, name="experiment")


@experiment_app.command("ktc")
def experiment_ktc(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/ktc"),
    demos: Annotated[int, typer.Option(min=1, max=50, help="People (one demo per arm).")] = 5,
    seed: Annotated[int, typer.Option(min=0, help="Scene seed.")] = 0,
    sensitivity: Annotated[
        bool, typer.Option(help="Also vary the drive train's friction and the person's caps.")
    ] = False,
) -> None:
    """Tables I and II: teaching time, jerk and hand force, KTC against the native teach mode,
    the same simulated people in both arms."""
    from hrca.experiments.ktc import teaching_experiment

    with _clean_errors(), console.status("teaching") as status:
        results = teaching_experiment(
            demos,
            out,
            seed,
            lambda c, i: status.update(f"{c}: demonstration {i + 1} done"),
            sensitivity,
        )
    table = Table(title=f"{demos} simulated people, one demonstration with each controller")
    for column in ("measure", "KTC", "native"):
        table.add_column(column, justify="right")
    for key in ("time_s", "jerk_norm", "jerk_norm_raw", "max_jerk", "peak_force_n"):
        table.add_row(
            key,
            *(
                "—" if (s := results[c][key]) is None else f"{s['mean']:.2f} ± {s['std']:.2f}"
                for c in ("ktc", "native")
            ),
        )
    table.add_row(
        "inserted",
        f"{results['ktc']['success']}/{demos}",
        f"{results['native']['success']}/{demos}",
    )
    console.print(table)
    console.print("Measures over the demonstrations that ended inserted.")
    console.print(f"Written to {out}/results.json, report.md and ktc_forces.png")


@experiment_app.command("writing")
def experiment_writing(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/writing"),
    word: Annotated[str, typer.Option(help="The word to write (letters: a c h l o r).")] = "hrca",
    force: Annotated[float, typer.Option(help="Force pressing the tip on the board [N].")] = 5.0,
) -> None:
    """The paper's contact-rich example: write a word on a whiteboard, z under force control."""
    from hrca.experiments.writing import writing_experiment

    with _clean_errors(), console.status(f"writing '{word}'"):
        results = writing_experiment(out, word, force)
    f, e = results["contact_force_n"], results["trace_error_mm"]
    console.print(
        f"Board force {f['mean']:.2f} ± {f['std']:.2f} N (set {force:.1f} N), in contact "
        f"{100 * results['in_contact']:.0f} % of the time, trace off the letters by "
        f"{e['median']:.2f} mm (median). Written to {out}/strokes.png, force.png, "
        "results.json and report.md"
    )


@experiment_app.command("generalization")
def experiment_generalization(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/generalization"),
    trials: Annotated[int, typer.Option(min=1, max=5000, help="Random placements.")] = 20,
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "learned",
    skill_path: Annotated[
        Path | None, typer.Option("--skill", help="Skill file (default: teach one first).")
    ] = None,
    workers: Annotated[int, typer.Option(min=1, max=64, help="Processes to run trials in.")] = 1,
) -> None:
    """The paper's generalisation experiment: one demonstration, random placements and holes."""
    import time

    from hrca.assembly.skill import Skill
    from hrca.experiments.generalization import demonstrate_and_learn, generalization_experiment

    start = time.monotonic()
    with _clean_errors():
        if skill_path is None:
            with console.status("teaching the demonstration (KTC, simulated worker)"):
                skill = demonstrate_and_learn(out)
        else:
            skill = Skill.load(skill_path)
        with console.status("trials") as status:

            def progress(i, row):
                status.update(f"trial {i + 1}/{trials}: {'ok' if row['success'] else 'failed'}")

            results = generalization_experiment(skill, trials, out, detector, progress, workers)
    console.print(
        f"{results['successes']}/{trials} assembled ({100 * results['success_rate']:.1f} %) in "
        f"{time.monotonic() - start:.0f} s. Written to {out}/results.json and report.md"
    )


@app.command()
def detect(
    backend: Annotated[str, typer.Option(help="Only 'sim' (the MuJoCo twin) so far.")] = "sim",
    seed: Annotated[int, typer.Option(min=0, help="Scene seed (bar placement).")] = 0,
    live: Annotated[bool, typer.Option(help="Track while the worker moves the bar.")] = False,
    duration: Annotated[
        float,
        typer.Option(callback=_checked(_duration), help="Length of the live run [s], ≤ 600."),
    ] = 5.0,
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "learned",
    out: Annotated[Path, typer.Option(help="Folder for the overlay image.")] = Path("out/detect"),
) -> None:
    """Hole poses in a camera frame (with an overlay image), or tracked at the detector's
    rate while the bar is carried about (--live)."""
    from PIL import Image

    from hrca.experiments.tracking import detect_frame, track_handover
    from hrca.randomness import Stream, stream
    from hrca.sim.camera import SimRGBDCamera
    from hrca.sim.cell import SimCell
    from hrca.vision.overlay import draw_detections
    from hrca.vision.pipeline import make_detector

    with _clean_errors():
        if backend != "sim":
            raise HrcaError(f"backend {backend!r} is not available for detect; use 'sim'")
        find_holes = make_detector(detector)
        cell = SimCell.from_seed(seed)
        out.mkdir(parents=True, exist_ok=True)
        with SimRGBDCamera(cell, stream(seed, Stream.CAMERA_NOISE)) as camera:
            if live:
                with console.status("tracking while the bar is carried"):
                    result = track_handover(cell, camera, find_holes, duration)
                shot = result.last
            else:
                shot = detect_frame(cell, camera, find_holes)
        Image.fromarray(draw_detections(shot.frame, shot.detections)).save(out / "overlay.png")
    table = Table(title=f"Holes found ({detector}), base frame")
    for column in ("hole", "x [mm]", "y [mm]", "z [mm]", "confidence", "error [mm]"):
        table.add_column(column, justify="right")
    for hole in shot.detections.holes:
        x, y, z = 1000 * hole.T_base_hole.position
        error = shot.errors.get(hole.index)
        table.add_row(
            "?" if hole.index is None else str(hole.index),
            f"{x:.2f}",
            f"{y:.2f}",
            f"{z:.2f}",
            f"{hole.confidence:.2f}",
            "—" if error is None else f"{1000 * error:.3f}",
        )
    console.print(table)
    if live:
        console.print(
            f"Tracked {result.frames} frames in {result.wall:.1f} s ({result.rate:.1f} Hz); "
            f"centre error median {1000 * result.median_error:.3f} mm, worst "
            f"{1000 * result.worst_error:.3f} mm; all holes found in "
            f"{100 * result.all_found:.0f} % of the frames"
        )
    else:
        console.print(f"Detection took {1000 * shot.latency:.0f} ms")
    console.print(f"Overlay: {out / 'overlay.png'}")


@experiment_app.command("detection-range")
def experiment_detection_range(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path(
        "out/detection_range"
    ),
    scenes: Annotated[int, typer.Option(min=1, max=100, help="Placements per angle.")] = 5,
) -> None:
    """Per-hole detection rate and 3-D error against the bar's rotation, learned and
    classical side by side."""
    from hrca.experiments.detection_range import detection_range_experiment

    with _clean_errors(), console.status("rendering and detecting") as status:
        detection_range_experiment(
            out, scenes=scenes, progress=lambda a: status.update(f"angle {a:g}° done")
        )
    console.print((out / "report.md").read_text(encoding="utf-8"))
    console.print(f"Written to {out}/results.json, report.md and detection_range.png")


vision_app = typer.Typer(
    help="Hole detector: datasets, training, evaluation.", no_args_is_help=True
)
app.add_typer(vision_app, name="vision")


@vision_app.command("synth")
def vision_synth(
    n: Annotated[int, typer.Option(min=1, help="Frames to render.")] = 100,
    seed: Annotated[int, typer.Option(min=0, help="Dataset seed.")] = 0,
    out: Annotated[Path, typer.Option(help="Output folder.")] = Path("out/vision/synth"),
) -> None:
    """Render a labelled dataset from the twin: RGB PNG, labelme JSON (one polygon per
    visible hole opening), 16-bit depth PNG [mm] and camera JSON per frame."""
    from rich.progress import Progress

    from hrca.vision.synthesis import synthesize

    with _clean_errors(), Progress(console=console) as bar:
        task = bar.add_task("rendering", total=n)
        files = synthesize(n, seed, out, lambda done, total: bar.update(task, completed=done))
    console.print(f"Wrote {len(files)} labelled frames to {out}")


@vision_app.command("train")
def vision_train(
    data: Annotated[list[Path], typer.Option("--data", help="labelme folders (repeatable).")],
    out: Annotated[Path, typer.Option(help="Checkpoint (.safetensors).")] = Path(
        "out/vision/model.safetensors"
    ),
    steps: Annotated[int, typer.Option(min=1, help="Optimiser steps.")] = 3000,
    architecture: Annotated[
        str, typer.Option(help="mobilenet_v3_fpn, efficientnet_lite0_fpn or resnet50_fpn.")
    ] = "mobilenet_v3_fpn",
    init: Annotated[
        Path | None, typer.Option(help="Local weights to start from (e.g. COCO).")
    ] = None,
    seed: Annotated[int, typer.Option(min=0, help="Seed of weights, order and augmentation.")] = 0,
) -> None:
    """Train a Mask R-CNN hole detector on labelme folders (from scratch, or from --init)."""
    from dataclasses import replace

    from rich.progress import Progress

    from hrca.vision.model import ModelConfig
    from hrca.vision.train import TrainConfig, train

    with _clean_errors():
        model_config = (
            ModelConfig.resnet50()
            if architecture == "resnet50_fpn"
            else ModelConfig(architecture=architecture)
        )
        config = replace(TrainConfig(), steps=steps, seed=seed)
        with Progress(console=console) as bar:
            task = bar.add_task("training", total=steps)
            result = train(
                data,
                out,
                config,
                model_config,
                init,
                lambda step, total, losses: bar.update(task, completed=step),
            )
    losses = ", ".join(f"{k} {v:.3f}" for k, v in result.final_losses.items())
    console.print(
        f"{result.steps} steps in {result.wall_time_s / 60:.1f} min; final losses: {losses}. "
        f"Checkpoint: {result.path}"
    )


@vision_app.command("eval")
def vision_eval(
    data: Annotated[list[Path], typer.Option("--data", help="labelme folders (repeatable).")],
    model: Annotated[
        Path | None, typer.Option(help="Checkpoint (default: the shipped light model).")
    ] = None,
    score: Annotated[
        float, typer.Option(callback=_checked(_score), help="Score threshold, in [0, 1].")
    ] = 0.5,
) -> None:
    """Mask AP (pycocotools), recall and precision at IoU 0.5, mask IoU, centre error and
    latency of a detector on labelme folders."""
    from hrca.vision.evaluate import evaluate
    from hrca.vision.model import SHIPPED_MODEL

    with _clean_errors(), console.status("evaluating"):
        result = evaluate(model or SHIPPED_MODEL, data, score)
    table = Table(title=f"{result.frames} frames, {result.holes} holes")
    table.add_column("measure")
    table.add_column("value", justify="right")
    for key, value in result.to_dict().items():
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)
