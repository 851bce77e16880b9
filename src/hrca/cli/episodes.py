"""`hrca episodes`: a dataset of demonstrations and assembly runs (docs/episodes.md): list,
show, trim, delete, record, re-record, add, export."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table
from rich.text import Text

from hrca.cli.app import Backend, CellFile, app, clean_errors, console
from hrca.errors import HrcaError

if TYPE_CHECKING:
    from hrca.episodes.dataset import EpisodeDataset, NewTake

episodes_app = typer.Typer(
    help="Datasets of episodes: demonstrations and assembly runs with an index.",
    no_args_is_help=True,
)
app.add_typer(episodes_app, name="episodes")

Dataset = Annotated[Path, typer.Argument(help="The dataset's folder (its index.json).")]
Number = Annotated[int, typer.Argument(min=0, help="The episode's number.")]


def _open(folder: Path, create: bool = False) -> EpisodeDataset:
    from hrca.episodes.dataset import EpisodeDataset

    return EpisodeDataset(folder, create=create)


@episodes_app.command(name="list")
def list_episodes(dataset: Dataset) -> None:
    """The episodes: number, kind, status, samples, length (and what a trim keeps), whether
    the insertion succeeded, when recorded (UTC), whether there is a camera recording."""
    with clean_errors():
        episodes = _open(dataset).episodes()
    table = Table(title=f"Episodes of {dataset}")
    for column in ("#", "kind", "status", "samples", "length [s]", "kept [s]", "ok", "recorded"):
        table.add_column(column, justify="right" if column in ("#", "samples") else "left")
    table.add_column("camera")
    for e in episodes:
        demonstration = e.kind == "demonstration"
        kept = "all" if e.trim is None else f"{e.trim.end - e.trim.start:.2f} {e.trim.method}"
        table.add_row(
            str(e.index),
            "demo" if demonstration else "run",
            Text(e.status, style="yellow" if e.status != "complete" else ""),
            str(e.samples) if demonstration else "—",
            f"{e.duration_s:.2f}" if demonstration else "—",
            kept if demonstration else "—",
            {True: "yes", False: "no", None: "—"}[e.success],
            e.created[:16].replace("T", " "),
            "yes" if e.camera_file is not None else "—",
        )
    console.print(table)
    console.print(f"{len(episodes)} episodes")


@episodes_app.command()
def show(
    dataset: Dataset,
    number: Number,
    out: Annotated[
        Path | None, typer.Option(help="The plot (PNG); default DATASET/episode_N.png.")
    ] = None,
) -> None:
    """One episode: its summary, and a plot of the path, speed, force and torque (the part a
    trim keeps shaded)."""
    from hrca.assembly.activity import tool_speed
    from hrca.episodes.plot import plot_demonstration

    with clean_errors():
        episode = _open(dataset).episode(number)
        if episode.kind != "demonstration":
            console.print(
                f"episode {number}: an assembly run, {episode.path} (run.json, insertion.png)"
            )
            return
        demo = episode.demonstration(trimmed=False)
        out = out or dataset / f"episode_{number:04d}.png"
        title = f"{dataset} episode {number}: {episode.task} ({episode.status})"
        plot_demonstration(demo, out, title, episode.trim)
    speed = tool_speed(demo.times, demo.positions)
    table = Table(title=f"Episode {number} of {dataset}", show_header=False)
    rows = [
        ("file", str(episode.file)),
        ("task", episode.task),
        ("status", episode.status + ("" if demo.complete else " (the recording never finished)")),
        (
            "robot, controller",
            f"{demo.metadata.get('robot', '')}, {demo.metadata.get('controller', '')}",
        ),
        ("samples", f"{len(demo)} over {demo.times[-1] - demo.times[0]:.2f} s"),
        (
            "kept",
            "all"
            if episode.trim is None
            else (
                f"{episode.trim.start - demo.times[0]:.3f}–"
                f"{episode.trim.end - demo.times[0]:.3f} s ({episode.trim.method})"
            ),
        ),
        ("peak speed", f"{1000 * speed.max():.1f} mm/s"),
        ("peak force", f"{abs(demo.wrench_control[:, :3]).max():.1f} N (compensated, per axis)"),
        (
            "events",
            ", ".join(f"{name} {t - demo.times[0]:.2f} s" for t, name in demo.events) or "—",
        ),
        (
            "hole",
            "—"
            if demo.hole is None
            else " ".join(f"{1000 * v:.1f}" for v in demo.hole.position) + " mm",
        ),
        (
            "calibration",
            "—" if episode.calibration is None else ", ".join(sorted(episode.calibration)),
        ),
        ("camera", "—" if episode.camera_file is None else str(episode.camera_file)),
    ]
    for name, value in rows:
        table.add_row(name, value)
    console.print(table)
    console.print(f"Plot: {out}")


@episodes_app.command()
def trim(
    dataset: Dataset,
    episodes: Annotated[str, typer.Argument(help="Episode number(s): N, N,M, A-B or all.")],
    start: Annotated[
        float | None, typer.Option(help="Keep from this time [s after the first sample].")
    ] = None,
    end: Annotated[float | None, typer.Option(help="Keep until this time [s].")] = None,
    start_speed: Annotated[
        float, typer.Option(help="Auto: speed [m/s] above which the activity has begun.")
    ] = 0.0001,
    end_speed: Annotated[
        float, typer.Option(help="Auto: mean speed [m/s] over the coming 0.2 s that goes on.")
    ] = 0.0005,
    force: Annotated[float, typer.Option(help="Auto: force [N] above which someone pushes.")] = 0.5,
    margin: Annotated[float, typer.Option(help="Auto: idle time kept at each end [s].")] = 0.0,
    undo: Annotated[bool, typer.Option(help="Keep everything again.")] = False,
) -> None:
    """Cut the idle start and end: found automatically (speed and force below thresholds),
    or by time with --start/--end. The samples stay in the file; the index keeps the cut."""
    from hrca.episodes.reference import resolve
    from hrca.episodes.trim import TrimThresholds, auto_trim, time_trim

    with clean_errors():
        data, chosen = resolve(f"{dataset}:{episodes}")
        thresholds = TrimThresholds(start_speed, end_speed, force=force, margin=margin)
        for episode in chosen:
            if episode.kind != "demonstration":
                console.print(f"episode {episode.index}: an assembly run, not trimmed")
                continue
            if undo:
                data.set_trim(episode.index, None)
                console.print(f"episode {episode.index}: all {episode.duration_s:.2f} s kept")
                continue
            demo = episode.demonstration(trimmed=False)
            by_time = start is not None or end is not None
            cut = time_trim(demo, start, end) if by_time else auto_trim(demo, thresholds)
            data.set_trim(episode.index, cut)
            first = demo.times[0]
            console.print(
                f"episode {episode.index}: kept {cut.start - first:.3f}–{cut.end - first:.3f} s "
                f"of {demo.times[-1] - first:.3f} s ({cut.method}); cut "
                f"{cut.start - first:.3f} s at the start, "
                f"{demo.times[-1] - cut.end:.3f} s at the end"
            )


@episodes_app.command()
def delete(
    dataset: Dataset,
    number: Number,
    yes: Annotated[bool, typer.Option("--yes", help="Do not ask.")] = False,
) -> None:
    """Delete an episode and its files (its number is not given again)."""
    with clean_errors():
        data = _open(dataset)
        episode = data.episode(number)
        if not yes and not typer.confirm(f"Delete episode {number} ({episode.path})?"):
            raise typer.Exit(1)
        data.delete(number)
    console.print(f"Deleted episode {number}")


@episodes_app.command()
def add(
    dataset: Dataset,
    source: Annotated[Path, typer.Argument(help="A demonstration file (HDF5) or a run folder.")],
    task: Annotated[str | None, typer.Option(help="What was done, in words.")] = None,
) -> None:
    """Copy a demonstration file (with its camera recording beside it, NAME.camera.h5) or an
    assembly run's folder into the dataset (created if there is none)."""
    from hrca.episodes.camera_recording import camera_path
    from hrca.episodes.dataset import DEFAULT_TASK

    with clean_errors():
        data = _open(dataset, create=True)
        if source.is_dir():
            episode = data.add_run(source, task or DEFAULT_TASK)
        else:
            camera = camera_path(source)
            episode = data.add_demonstration(
                source, task or DEFAULT_TASK, camera if camera.exists() else None
            )
    console.print(f"Added episode {episode.index}: {episode.kind}, {episode.status}")


def _record(
    take: NewTake,
    backend: str,
    config: Path | None,
    seed: int,
    person: int,
    idle: float,
    camera_rate: float,
) -> bool | None:
    """Record one demonstration into `take` on the twin (with its camera at `camera_rate`
    [Hz], 0: none) or on the cell (the camera's frame before teaching); whether it ended
    inserted (None: not known, on the cell)."""
    if backend == "melfa":
        if config is None:
            raise HrcaError("--backend melfa needs --config cell.toml")
        from hrca.cli.cell import teach_on_cell_file

        teach_on_cell_file(config, take.demonstration, None, take.camera)
        return None
    if backend != "sim":
        raise HrcaError(f"backend must be 'sim' or 'melfa', got {backend!r}")
    from hrca.cell.twin.camera_capture import TwinCameraCapture
    from hrca.cell.twin.teaching import teach_in_twin

    capture = None if camera_rate == 0 else TwinCameraCapture(take.camera, 1 / camera_rate, seed)
    with console.status(f"teaching in the twin (scene {seed}, person {person})"):
        run = teach_in_twin(
            seed,
            person,
            take.demonstration,
            idle=(idle, idle),
            scenario=None if capture is None else capture.attach,
        )
    if capture is not None:
        capture.close()
    return run.inserted


Seed = Annotated[int, typer.Option(min=0, help="Twin: the scene seed (bar placement).")]
Person = Annotated[int, typer.Option(min=0, help="Twin: the simulated person's seed.")]
Idle = Annotated[
    float,
    typer.Option(min=0.0, max=10.0, help="Twin: the person's hands off at each end [s]."),
]
CameraRate = Annotated[
    float,
    typer.Option(
        min=0.0, max=30.0, help="Twin: camera frames per second recorded beside it (0: none)."
    ),
]


@episodes_app.command()
def record(
    dataset: Dataset,
    backend: Backend = "sim",
    config: CellFile = None,
    seed: Seed = 0,
    person: Person = 100,
    idle: Idle = 0.0,
    camera_rate: CameraRate = 5.0,
    task: Annotated[str | None, typer.Option(help="What is done, in words.")] = None,
) -> None:
    """Record a new demonstration episode (the dataset is created if there is none): in the
    twin the simulated person teaches; on the cell a person does, between two pedal presses."""
    from hrca.episodes.dataset import DEFAULT_TASK

    with clean_errors():
        data = _open(dataset, create=True)
        with data.recording(task or DEFAULT_TASK) as take:
            success = _record(take, backend, config, seed, person, idle, camera_rate)
        episode = data.update(take.index, success=success)
    console.print(
        f"Episode {episode.index}: {episode.status}, {episode.samples} samples, "
        f"{episode.duration_s:.2f} s → {episode.path}"
    )


@episodes_app.command()
def rerecord(
    dataset: Dataset,
    number: Annotated[
        int | None, typer.Argument(min=0, help="The episode (default: the last).")
    ] = None,
    backend: Backend = "sim",
    config: CellFile = None,
    seed: Seed = 0,
    person: Person = 100,
    idle: Idle = 0.0,
    camera_rate: CameraRate = 5.0,
) -> None:
    """Record an episode again: the new take replaces it (same number) once complete; an
    unfinished one is kept as an episode of its own and the old take stays."""
    with clean_errors():
        data = _open(dataset)
        number = data.last().index if number is None else number
        with data.rerecording(number) as take:
            success = _record(take, backend, config, seed, person, idle, camera_rate)
        if not take.replaced:
            raise HrcaError(
                f"the new take did not finish: episode {number} stays as it was, the unfinished "
                f"take is episode {data.last().index}"
            )
        episode = data.update(number, success=success)
    console.print(
        f"Episode {episode.index} re-recorded: {episode.status}, {episode.samples} samples, "
        f"{episode.duration_s:.2f} s"
    )


FORMATS = ("lerobot", "robomimic", "mcap")


@episodes_app.command(name="export")
def export_episodes(
    dataset: Dataset,
    out: Annotated[
        Path, typer.Option(help="LeRobot: a new folder; robomimic: FILE.hdf5; MCAP: FILE.mcap.")
    ],
    format: Annotated[str, typer.Option(help="lerobot, robomimic or mcap.")] = "lerobot",
    episodes: Annotated[
        str, typer.Option(help="Which: all, N, N,M or A-B (demonstrations only).")
    ] = "all",
    fps: Annotated[
        float | None,
        typer.Option(help="Frames per second of the export (LeRobot 30, robomimic 20)."),
    ] = None,
    allow_incomplete: Annotated[
        bool, typer.Option(help="Export recordings that never finished too.")
    ] = False,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing export.")] = False,
) -> None:
    """Export demonstrations, trimmed as the index says, to LeRobot v3.0 (parquet + video),
    robomimic (HDF5) or MCAP (Foxglove), numbered 0..N−1 in the dataset's order
    (docs/exports.md)."""
    from hrca.episodes.export_episode import ExportEpisode
    from hrca.episodes.reference import resolve

    with clean_errors():
        if format not in FORMATS:
            raise HrcaError(f"--format must be one of {list(FORMATS)}, got {format!r}")
        _, chosen = resolve(f"{dataset}:{episodes}")
        demonstrations = [e for e in chosen if e.kind == "demonstration"]
        if not allow_incomplete:
            demonstrations = [e for e in demonstrations if e.status == "complete"]
        left = [e.index for e in chosen if e not in demonstrations]
        if not demonstrations:
            raise HrcaError(f"no complete demonstration among episodes {episodes} of {dataset}")
        items = [
            ExportEpisode(
                number,
                e.file,
                e.camera_file,
                e.task,
                e.success,
                None if e.trim is None else (e.trim.start, e.trim.end),
            )
            for number, e in enumerate(demonstrations)
        ]
        options = {"allow_incomplete": allow_incomplete, "overwrite": overwrite}
        with console.status(f"exporting {len(items)} episodes to {format}"):
            if format == "lerobot":
                from hrca.episodes.lerobot import export_lerobot

                written = export_lerobot(items, out, fps or 30.0, **options)
            elif format == "robomimic":
                from hrca.episodes.robomimic import export_robomimic

                written = export_robomimic(items, out, fps or 20.0, **options)
            else:
                from hrca.episodes.mcap_export import export_mcap

                written = export_mcap(items, out, **options)
    numbers = ", ".join(f"{e.index}→{n}" for n, e in enumerate(demonstrations))
    console.print(f"Exported {len(items)} episodes ({numbers}) to {written}")
    if left:
        console.print(f"Left out (runs or unfinished): {left}")
