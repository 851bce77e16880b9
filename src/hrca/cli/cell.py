"""The commands that run the collaborative task, in the twin or on the real cell: demo,
teach, learn, assemble, correction, check, detect."""

from __future__ import annotations

import contextlib
import math
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table
from rich.text import Text

from hrca.cli.app import (
    Backend,
    CellFile,
    Steps,
    app,
    checked,
    clean_errors,
    console,
    live_duration,
    print_error,
    scene_steps,
)
from hrca.cli.tables import twin_table
from hrca.errors import HrcaError

if TYPE_CHECKING:
    from hrca.cell.config import CellConfig

#: The option that writes a rerun record of a session.
RerunFile = Annotated[
    Path | None,
    typer.Option(
        "--rerun",
        metavar="FILE.rrd",
        help="Write a rerun record of the session to FILE.rrd (`hrca view FILE.rrd` opens it).",
    ),
]


def _rerun_record(path: Path | None, name: str, config: CellConfig | None = None) -> Any:
    """A `RerunRecorder` writing `path` as a context manager (None: a no-op one giving None);
    on a real cell with `config`'s F/T sensor frame."""
    if path is None:
        return contextlib.nullcontext()
    from hrca.cell.rerun_record import RerunRecorder

    sensor = None if config is None else config.device("force_torque")
    return RerunRecorder(path, name, T_tool_sensor=getattr(sensor, "T_tool_sensor", None))


def _scenario(recorder: Any) -> Any:
    """The twin's `scenario` hook that records the run (None without a recorder)."""
    return None if recorder is None else recorder.attach_twin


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
    steps: Steps = "pedal",
    rerun: Annotated[
        bool,
        typer.Option(
            help="Write a rerun record of each session: OUT/teaching.rrd, OUT/run_N/run.rrd "
            "(`hrca view OUT` opens them all)."
        ),
    ] = False,
) -> None:
    """The whole story in the twin: teach once with the KTC, learn the skill, then assemble
    with the bar placed at random and a random hole, the camera and the pedal in the loop
    (with --steps scene: the worker's hand in view, the steps seen by the cell)."""
    from hrca.assembly.run_folder import write_run
    from hrca.cell.twin.assembly import assemble_in_twin
    from hrca.cell.twin.teaching import demonstrate_and_learn
    from hrca.vision.pipeline import make_detector

    with clean_errors():
        settings = scene_steps(steps)
        teaching = out / "teaching.rrd" if rerun else None
        with (
            _rerun_record(teaching, "teaching") as recorder,
            console.status("1/3 teaching: the simulated worker guides the robot (KTC)"),
        ):
            skill = demonstrate_and_learn(out, scenario=_scenario(recorder))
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
                record = out / f"run_{i}" / "run.rrd" if rerun else None
                with _rerun_record(record, f"run {i}, seed {seed + i}") as recorder:
                    run = assemble_in_twin(
                        skill,
                        seed + i,
                        find_holes,
                        scene_steps=settings,
                        scenario=_scenario(recorder),
                    )
                write_run(out / f"run_{i}", run.outcome, {"scene_seed": run.seed})
                done.append(run)
    console.print(twin_table(f"{runs} assemblies in the twin ({detector} detector)", done))
    ok = sum(run.outcome.success for run in done)
    console.print(f"{ok}/{runs} assembled. Run folders: {out}/run_*/ (run.json, insertion.png)")
    if rerun:
        console.print(f"Rerun records: {out}/teaching.rrd, {out}/run_*/run.rrd (hrca view {out})")


@app.command()
def learn(
    demonstrations: Annotated[
        list[str],
        typer.Argument(
            help="Demonstration files (HDF5) or episodes of a dataset (DATASET:N, DATASET:A-B, "
            "DATASET:all): several of the same insertion make one skill."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Skill file to write (JSON).")] = Path("skill.json"),
    n_basis: Annotated[int, typer.Option(min=6, help="Basis functions per dimension.")] = 60,
    allow_incomplete: Annotated[
        bool,
        typer.Option(help="Learn from a recording that never finished (complete = 0)."),
    ] = False,
) -> None:
    """Learn the insertion skill (pose DMP in the hole's frame) from one demonstration, or
    from several: the DMP fitted to their time-aligned mean, their spread reported."""
    from hrca.assembly.skill import Skill
    from hrca.episodes.reference import is_reference, resolve
    from hrca.files import refuse_same_file
    from hrca.recording import read_demonstration

    with clean_errors():
        demos, files, episodes = [], [], []
        for name in demonstrations:
            if is_reference(name):
                dataset, chosen = resolve(name)
                for episode in chosen:
                    refuse_same_file(out, episode.file, "the demonstration")
                    demos.append(episode.demonstration())
                    files.append(str(episode.file))
                    episodes.append(f"{dataset.folder}:{episode.index}")
            else:
                refuse_same_file(out, name, "the demonstration")
                demos.append(read_demonstration(name))
                files.append(name)
        source = {"file": files[0]} if len(files) == 1 else {"files": files}
        if episodes:
            source["episodes"] = episodes
        skill = Skill.from_demonstrations(demos, n_basis, source, allow_incomplete)
        skill.save(out)
    if len(demos) == 1:
        demo = demos[0]
        seconds = float(demo.times[-1] - demo.times[0])
        console.print(
            f"Learned from {files[0]}: {len(demo)} samples ({seconds:.1f} s) in the file, "
            f"{skill.source['samples']} kept after trimming the rests at both ends "
            f"({skill.source['duration_s']:.1f} s of motion). Skill: {out}"
        )
        return
    spread, angle = skill.source["spread_mm"], skill.source["spread_deg"]
    durations = ", ".join(f"{d:.1f}" for d in skill.source["durations_s"])
    console.print(
        f"Learned from {len(demos)} demonstrations ({durations} s of motion) their "
        f"time-aligned mean, {skill.source['duration_s']:.1f} s. Spread about it: "
        f"{spread['mean']:.2f} mm mean, {spread['max']:.2f} mm max; {angle['mean']:.2f}° mean, "
        f"{angle['max']:.2f}° max; the ends {skill.source['end_spread_mm']:.2f} mm apart (RMS). "
        f"Skill: {out}"
    )


@app.command()
def assemble(
    skill_path: Annotated[Path, typer.Option("--skill", help="Skill file (JSON).")],
    hole: Annotated[str, typer.Option(help="Target hole: 0, 1, 2 or random.")] = "random",
    backend: Backend = "sim",
    config: CellFile = None,
    seed: Annotated[int, typer.Option(min=0, help="Scene seed (bar placement) in the twin.")] = 1,
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "learned",
    out: Annotated[Path, typer.Option(help="Run folder.")] = Path("out/assembly"),
    correction: Annotated[
        Path | None,
        typer.Option(
            help="Camera correction file: read (if there is one), used, updated by the run's "
            "search and written back (`hrca correction FILE` shows or resets it)."
        ),
    ] = None,
    joint_fit: Annotated[
        bool, typer.Option(help="Fit the holes jointly to the cell's bar (else each alone).")
    ] = True,
    steps: Steps = "pedal",
    rerun: RerunFile = None,
) -> None:
    """One assembly: pedal, localise, insert, hold, release (with --steps scene the cell sees
    the steps for itself; in the twin the worker's hand is then in view)."""
    from hrca.assembly.correction import CalibrationLearner
    from hrca.assembly.run_folder import write_run
    from hrca.assembly.skill import Skill
    from hrca.cell.twin.assembly import assemble_in_twin
    from hrca.vision.pipeline import make_detector

    with clean_errors():
        if backend not in ("sim", "melfa"):
            raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
        if backend == "melfa" and config is None:
            raise HrcaError("--backend melfa needs --config cell.toml")
        if hole != "random" and hole not in ("0", "1", "2"):
            raise HrcaError(f"hole must be 0, 1, 2 or random, got {hole!r}")
        settings = scene_steps(steps)
        skill = Skill.load(skill_path)
        target = None if hole == "random" else int(hole)
        learner = None
        if correction is not None:
            learner = (
                CalibrationLearner.load(correction) if correction.exists() else CalibrationLearner()
            )
        find_holes = make_detector(detector, joint_fit)
        if backend == "melfa":
            from hrca.cell.config import load_cell_config
            from hrca.cell.events import EventBus
            from hrca.cell.real import assemble_on_cell
            from hrca.cli.progress import print_event

            assert config is not None
            cell = load_cell_config(config)
            events = EventBus()
            events.subscribe(print_event)
            with _rerun_record(rerun, f"assembly on {config}", cell) as recorder:
                if recorder is not None:
                    recorder.attach(events)
                outcome = assemble_on_cell(
                    cell,
                    skill,
                    find_holes,
                    target,
                    events=events,
                    learner=learner,
                    scene_steps=settings,
                )
            _keep_correction(correction, learner)
            write_run(out, outcome, {"cell": str(config)})
            console.print(f"{outcome.message}. Run folder: {out}")
            _said_recorded(rerun)
            if not outcome.success:
                raise typer.Exit(1)
            return
        with (
            _rerun_record(rerun, f"assembly, seed {seed}") as recorder,
            console.status("assembling"),
        ):
            run = assemble_in_twin(
                skill,
                seed,
                find_holes,
                target,
                learner=learner,
                scenario=_scenario(recorder),
                scene_steps=settings,
            )
        _keep_correction(correction, learner)
        write_run(out, run.outcome, {"scene_seed": seed})
    console.print(twin_table("Assembly in the twin", [run]))
    console.print(f"Run folder: {out}")
    _said_recorded(rerun)
    if not run.outcome.success:
        raise typer.Exit(1)


def _said_recorded(path: Path | None) -> None:
    if path is not None:
        console.print(f"Rerun record: {path} (hrca view {path})")


def _keep_correction(path: Path | None, learner) -> None:
    """Write the learner back to `path` and say what it corrects now."""
    if path is None:
        return
    learner.save(path)
    console.print(f"Camera correction: {_describe(learner.correction())} → {path}")


def _describe(correction) -> str:
    if correction.observations == 0:
        return "none (the camera is taken as it is)"
    return (
        f"{1e3 * correction.shift:.2f} mm, {math.degrees(correction.angle):.2f}° from "
        f"{correction.observations} holes found by search"
    )


@app.command(name="correction")
def show_correction(
    path: Annotated[Path, typer.Argument(help="Camera correction file (JSON).")],
    reset: Annotated[
        bool, typer.Option(help="Forget every observation (after a new calibration).")
    ] = False,
) -> None:
    """Show the camera correction the searches have taught (`hrca assemble --correction`),
    or reset it."""
    from hrca.assembly.correction import CalibrationLearner

    with clean_errors():
        learner = CalibrationLearner.load(path)
        if reset:
            learner.reset()
            learner.save(path)
        console.print(f"{path}: {_describe(learner.correction())}")


def teach_on_cell_file(
    config_path: Path, out: Path, rerun: Path | None, camera: Path | None = None
) -> None:
    """Teach on the real cell of `config_path`: the holes found first (learned detector, if
    the cell has a camera; its frame kept as the camera recording `camera` where given),
    pedal to start (hands off), pedal to end; recorded to `rerun` where given."""
    from hrca.cell.config import load_cell_config
    from hrca.cell.events import EventBus
    from hrca.cell.real import teach_on_cell
    from hrca.cli.progress import print_event
    from hrca.vision.pipeline import make_detector

    config = load_cell_config(config_path)
    events = EventBus()
    events.subscribe(print_event)
    detector = make_detector("learned") if config.device("camera") is not None else None
    with _rerun_record(rerun, f"teaching on {config_path}", config) as recorder:
        if recorder is not None:
            recorder.attach(events)
        teach_on_cell(config, out, detector, events, camera_recording=camera)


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
    rerun: RerunFile = None,
) -> None:
    """Record one demonstration of the insertion: in the twin the simulated person pushes; on
    the real cell a person does, between two pedal presses."""
    from hrca.experiments.ktc import demonstrate, measures

    with clean_errors():
        if backend == "melfa":
            if config is None or controller != "ktc":
                raise HrcaError("--backend melfa needs --config cell.toml and --controller ktc")
            teach_on_cell_file(config, out, rerun)
            _said_recorded(rerun)
            return
        if backend != "sim":
            raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
        if rerun is not None and controller != "ktc":
            raise HrcaError("--rerun records a teaching session: only with --controller ktc")
        with (
            _rerun_record(rerun, f"teaching, seed {seed}, person {person}") as recorder,
            console.status(f"teaching with {controller}"),
        ):
            run = demonstrate(controller, seed, person, out, scenario=_scenario(recorder))
    figures = measures(run)
    console.print(
        f"{'Inserted' if run.inserted else 'Not inserted'} after {figures['time_s']:.2f} s; "
        f"peak hand force {figures['peak_force_n']:.1f} N, jerk norm {figures['jerk_norm']:.2f} "
        f"m/s³; stop: {run.stop}. Written to {out}"
    )
    _said_recorded(rerun)


@app.command()
def check(
    config: Annotated[Path, typer.Option(help="Cell file (TOML).")],
) -> None:
    """Connect to each device of a real cell in turn and report what works, then whether the
    calibration kept beside the cell file still fits it (warnings, in yellow, do not fail)."""
    from hrca.cell.check import check_cell
    from hrca.cell.config import load_cell_config

    try:
        reports = check_cell(load_cell_config(config))
    except HrcaError as error:
        print_error(error)
        raise typer.Exit(1) from error
    table = Table(title=f"Devices of {config}")
    table.add_column("device")
    table.add_column("ok")
    for column in ("message", "figures"):  # paths and addresses folded, never cut
        table.add_column(column, overflow="fold")
    for report in reports:
        figures = ", ".join(f"{k} {v:.4g}" for k, v in report.figures.items())
        if not report.ok:
            ok, message = Text("no", style="red"), Text(report.message)
        elif report.warning:
            ok, message = Text("warn", style="yellow"), Text(report.message, style="yellow")
        else:
            ok, message = Text("yes"), Text(report.message)
        table.add_row(report.name, ok, message, figures)
    console.print(table)
    if not all(report.ok for report in reports):
        raise typer.Exit(1)


@app.command()
def detect(
    backend: Annotated[str, typer.Option(help="Only 'sim' (the MuJoCo twin) so far.")] = "sim",
    seed: Annotated[int, typer.Option(min=0, help="Scene seed (bar placement).")] = 0,
    live: Annotated[bool, typer.Option(help="Track while the worker moves the bar.")] = False,
    duration: Annotated[
        float,
        typer.Option(callback=checked(live_duration), help="Length of the live run [s], ≤ 600."),
    ] = 5.0,
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "learned",
    fast: Annotated[
        bool,
        typer.Option(
            "--fast/--whole-frame",
            help="Learned: the model sees only the region above the table (the default), "
            "or the whole frame.",
        ),
    ] = True,
    track: Annotated[
        bool,
        typer.Option(
            help="With --live: detect every --every frames, track in between, and compare "
            "each tracked frame with a fresh detection."
        ),
    ] = False,
    every: Annotated[int, typer.Option(min=1, help="Frames between detections (--track).")] = 10,
    out: Annotated[Path, typer.Option(help="Folder for the overlay image.")] = Path("out/detect"),
) -> None:
    """Hole poses in a camera frame (with an overlay image), or tracked at the detector's
    rate while the bar is carried about (--live; --track: detected every few frames and
    tracked in between)."""
    from PIL import Image

    from hrca.experiments.tracking import detect_frame, track_handover
    from hrca.randomness import Stream, stream
    from hrca.sim.camera import SimRGBDCamera
    from hrca.sim.cell import SimCell
    from hrca.vision.overlay import draw_detections
    from hrca.vision.pipeline import make_detector
    from hrca.vision.tracking import HoleTracker, TrackerSettings

    with clean_errors():
        if backend != "sim":
            raise HrcaError(f"backend {backend!r} is not available for detect; use 'sim'")
        if track and not live:
            raise HrcaError("--track follows the bar while it is carried: only with --live")
        find_holes = make_detector(detector, fast=fast)
        tracker = HoleTracker(find_holes, settings=TrackerSettings(redetect_every=every))
        cell = SimCell.from_seed(seed)
        out.mkdir(parents=True, exist_ok=True)
        with SimRGBDCamera(cell, stream(seed, Stream.CAMERA_NOISE)) as camera:
            if live:
                with console.status("tracking while the bar is carried"):
                    result = track_handover(
                        cell, camera, find_holes, duration, tracker if track else None, track
                    )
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
        if result.tracking is not None:
            t = result.tracking
            console.print(
                f"{t.keyframes} detections ({t.detect_ms_median:.0f} ms median), {t.tracked} "
                f"tracked frames ({t.update_ms_median:.1f} ms median, p95 "
                f"{t.update_ms_p95:.1f} ms: {t.update_rate:.0f} Hz), lost {t.lost} times; "
                f"{t.processing_rate:.1f} frames/s of processing (rendering excluded). Tracked "
                f"against a fresh detection: median {1000 * t.vs_fresh_median:.3f} mm, worst "
                f"{1000 * t.vs_fresh_max:.3f} mm; against the twin: median "
                f"{1000 * t.vs_truth_median:.3f} mm, worst {1000 * t.vs_truth_max:.3f} mm"
            )
    else:
        console.print(f"Detection took {1000 * shot.latency:.0f} ms")
    console.print(f"Overlay: {out / 'overlay.png'}")
