"""The paper's experiments: ``hrca experiment ktc|writing|generalization|detection-range``,
and its future work: ``hrca experiment steps``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from hrca.cli.app import clean_errors, console, experiment_app

#: Where an experiment's trials run (`hrca.experiments.executor`).
EngineOption = Annotated[
    str, typer.Option(help="Where the trials run: process, ray or dask (docs/sweeps.md).")
]
AddressOption = Annotated[
    str | None,
    typer.Option(
        help="A Ray (ray://host:10001, host:6379) or Dask (tcp://host:8786) cluster to join "
        "(default: a local one of --workers processes)."
    ),
]
WorkersOption = Annotated[
    int, typer.Option(min=1, max=64, help="Worker processes to run the trials in.")
]


def check_engine(engine: str, address: str | None) -> None:
    """Refuse a bad --engine/--address before anything slow starts."""
    from hrca.experiments.executor import check_engine as check

    check(engine, address)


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

    with clean_errors(), console.status("teaching") as status:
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

    with clean_errors(), console.status(f"writing '{word}'"):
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
    workers: WorkersOption = 1,
    joint_fit: Annotated[
        bool, typer.Option(help="Fit the holes jointly to the cell's bar (else each alone).")
    ] = True,
    engine: EngineOption = "process",
    address: AddressOption = None,
) -> None:
    """The paper's generalisation experiment: one demonstration, random placements and holes."""
    import time

    from hrca.experiments.generalization import generalization_experiment

    start = time.monotonic()
    with clean_errors():
        check_engine(engine, address)
        skill = _skill(skill_path, out)
        with console.status("trials") as status:

            def progress(i, row):
                status.update(f"trial {i + 1}/{trials}: {'ok' if row['success'] else 'failed'}")

            results = generalization_experiment(
                skill, trials, out, detector, progress, workers, joint_fit, engine, address
            )
    console.print(
        f"{results['successes']}/{trials} assembled ({100 * results['success_rate']:.1f} %) in "
        f"{time.monotonic() - start:.0f} s. Written to {out}/results.json and report.md"
    )


def _skill(skill_path: Path | None, out: Path):
    """The skill of `skill_path`, or one taught in the twin first (into `out`)."""
    from hrca.assembly.skill import Skill
    from hrca.cell.twin.teaching import demonstrate_and_learn

    if skill_path is not None:
        return Skill.load(skill_path)
    with console.status("teaching the demonstration (KTC, simulated worker)"):
        return demonstrate_and_learn(out)


@experiment_app.command("miscalibration")
def experiment_miscalibration(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/miscalibration"),
    trials: Annotated[int, typer.Option(min=1, max=5000, help="Seeds per combination.")] = 20,
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "classical",
    skill_path: Annotated[
        Path | None, typer.Option("--skill", help="Skill file (default: teach one first).")
    ] = None,
    workers: WorkersOption = 1,
    error: Annotated[
        list[str] | None,
        typer.Option(help="A calibration error MM,DEG (repeatable; default: the sweep)."),
    ] = None,
    clearance: Annotated[
        list[float] | None, typer.Option(help="A clearance [mm] (repeatable; default: the sweep).")
    ] = None,
    treatment: Annotated[
        list[str] | None,
        typer.Option(help="'no search', 'search, admittance' or 'search, stiffness' (repeatable)."),
    ] = None,
    learning_runs: Annotated[
        int, typer.Option(min=0, max=1000, help="Runs of each learning sequence (0: none).")
    ] = 20,
    engine: EngineOption = "process",
    address: AddressOption = None,
) -> None:
    """Insertion with the camera's calibration off and tight holes, with and without the
    force-guided search."""
    from hrca.errors import InvalidInputError
    from hrca.experiments.miscalibration import (
        CLEARANCES_MM,
        ERRORS,
        TREATMENTS,
        miscalibration_experiment,
    )

    with clean_errors():
        try:
            errors = (
                tuple(tuple(float(v) for v in e.split(",")) for e in error) if error else ERRORS
            )
        except ValueError as failure:
            raise InvalidInputError(f"--error must be MM,DEG, got {error}") from failure
        if any(len(e) != 2 for e in errors):
            raise InvalidInputError(f"--error must be MM,DEG, got {error}")
        unknown = set(treatment or ()) - set(TREATMENTS)
        if unknown:
            raise InvalidInputError(f"--treatment must be one of {list(TREATMENTS)}, got {unknown}")
        check_engine(engine, address)
        skill = _skill(skill_path, out)
        with console.status("trials") as status:
            miscalibration_experiment(
                skill,
                trials,
                out,
                detector,
                workers,
                errors,
                tuple(clearance) if clearance else CLEARANCES_MM,
                tuple(treatment) if treatment else tuple(TREATMENTS),
                lambda done, total: status.update(f"trial {done}/{total}"),
                learning_runs,
                engine,
                address,
            )
    console.print((out / "report.md").read_text(encoding="utf-8"))
    console.print(f"Written to {out}/results.json and report.md")


@experiment_app.command("moving-bar")
def experiment_moving_bar(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/moving_bar"),
    trials: Annotated[int, typer.Option(min=1, max=5000, help="Carried bars.")] = 20,
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "classical",
    skill_path: Annotated[
        Path | None, typer.Option("--skill", help="Skill file (default: teach one first).")
    ] = None,
    workers: WorkersOption = 1,
    engine: EngineOption = "process",
    address: AddressOption = None,
) -> None:
    """A bar carried 2–5 cm and turned up to 15° while the robot approaches: the goal follows
    the hole (and, for comparison, the hole seen once)."""
    from hrca.experiments.moving_bar import moving_bar_experiment

    with clean_errors():
        check_engine(engine, address)
        skill = _skill(skill_path, out)
        with console.status("trials") as status:
            moving_bar_experiment(
                skill,
                trials,
                out,
                detector,
                workers,
                lambda done, total: status.update(f"trial {done}/{total}"),
                engine,
                address,
            )
    console.print((out / "report.md").read_text(encoding="utf-8"))
    console.print(f"Written to {out}/results.json and report.md")


@experiment_app.command("faults")
def experiment_faults(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/faults"),
    detector: Annotated[str, typer.Option(help="learned or classical.")] = "classical",
    skill_path: Annotated[
        Path | None, typer.Option("--skill", help="Skill file (default: teach one first).")
    ] = None,
    case: Annotated[
        list[str] | None,
        typer.Option(help="Only this case, FAULT:SESSION (repeatable; default: every case)."),
    ] = None,
    twin_config: Annotated[
        Path | None,
        typer.Option(
            help="The protocol twin's cell file, for the link faults through the real drivers "
            "(default: configs/twin-cell.toml where it is; without one they are left out)."
        ),
    ] = None,
) -> None:
    """Whole teaching and assembly sessions in the twin with one fault injected per run (the
    F/T sensor, the camera, the pedal, the recording), a command monitor counting unsafe
    commands and the recording's lost samples."""
    from hrca.errors import HrcaError
    from hrca.experiments.faults import cases, faults_experiment

    with clean_errors():
        shipped = Path("configs/twin-cell.toml")
        twin = twin_config or (shipped if shipped.is_file() else None)
        known = cases(twin is not None)
        chosen = None
        if case:
            chosen = [tuple(c.split(":", 1)) for c in case]
            for c in chosen:
                if c not in known:
                    names = ", ".join(f"{f}:{s}" for f, s in known)
                    raise HrcaError(f"no case {':'.join(c)}; the cases are {names}")
        skill = _skill(skill_path, out)
        with console.status("cases") as status:
            faults_experiment(
                skill,
                detector,
                out,
                chosen,
                lambda done, total: status.update(f"case {done}/{total}"),
                twin,
            )
    console.print((out / "report.md").read_text(encoding="utf-8"))
    console.print(f"Written to {out}/results.json and report.md")


@experiment_app.command("soak")
def experiment_soak(
    config: Annotated[Path, typer.Option(help="Cell file (the protocol twin's, or a cell's).")],
    minutes: Annotated[float, typer.Option(min=0.05, max=600.0, help="How long [min].")] = 10.0,
    out: Annotated[Path, typer.Option(help="Folder for soak.h5 and results.json.")] = Path(
        "out/soak"
    ),
) -> None:
    """The control loop at the controller's period against a cell file's robot and F/T
    sensor for minutes, recording on: cycle figures, lost replies, memory, the file whole."""
    from hrca.cell.config import load_cell_config
    from hrca.experiments.soak import soak

    with clean_errors():
        cell = load_cell_config(config)
        with console.status("soak") as status:
            report = soak(
                cell, 60.0 * minutes, out, progress=lambda t: status.update(f"soak: {t:.0f} s")
            )
    link, memory = report["link"] or {}, report["memory_bytes"]
    console.print(
        f"{report['cycles']} cycles in {minutes:g} min; send interval p50 "
        f"{1e3 * (link.get('cycle_p50') or 0):.3f} ms, p99 {1e3 * (link.get('cycle_p99') or 0):.3f}"
        f" ms, max {1e3 * (link.get('cycle_max') or 0):.3f} ms; missed {link.get('missed_cycles')},"
        f" lost {link.get('lost')}, late {link.get('late')}; memory {memory[0] / 2**20:.1f} → "
        f"{memory[-1] / 2**20:.1f} MiB; file whole: {report['file']['whole']}"
        + (f"; stopped: {report['error']}" if report["error"] else "")
    )
    console.print(f"Written to {out}/results.json")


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

    with clean_errors(), console.status("rendering and detecting") as status:
        detection_range_experiment(
            out, scenes=scenes, progress=lambda a: status.update(f"angle {a:g}° done")
        )
    console.print((out / "report.md").read_text(encoding="utf-8"))
    console.print(f"Written to {out}/results.json, report.md and detection_range.png")


@experiment_app.command("steps")
def experiment_steps(
    out: Annotated[Path, typer.Option(help="Folder for the results.")] = Path("out/steps"),
    runs: Annotated[int, typer.Option(min=1, max=5000, help="Assemblies.")] = 200,
    detector: Annotated[str, typer.Option(help="learned or classical (localisation).")] = (
        "classical"
    ),
    skill_path: Annotated[
        Path | None, typer.Option("--skill", help="Skill file (default: teach one first).")
    ] = None,
    test: Annotated[bool, typer.Option("--test", help="A quick check: 3 assemblies.")] = False,
    workers: WorkersOption = 1,
    engine: EngineOption = "process",
    address: AddressOption = None,
) -> None:
    """Steps seen by the cell (no pedal): the bar placed and the parts added inferred from the
    camera and the F/T sensor, the worker's hand in view; precision, recall, delays and false
    triggers against the worker's own moments."""
    import time

    from hrca.assembly.skill import Skill
    from hrca.cell.twin.teaching import demonstrate_and_learn
    from hrca.experiments.steps import steps_experiment

    runs = 3 if test else runs
    start = time.monotonic()
    with clean_errors():
        check_engine(engine, address)
        if skill_path is None:
            with console.status("teaching the demonstration (KTC, simulated worker)"):
                skill = demonstrate_and_learn(out)
        else:
            skill = Skill.load(skill_path)
        with console.status("assemblies") as status:

            def progress(i, row):
                marks = " ".join(f"{k} {v['outcome']}" for k, v in row["boundaries"].items())
                status.update(f"run {i + 1}/{runs}: {marks}")

            results = steps_experiment(
                skill, runs, out, detector, progress, None, workers, engine, address
            )
    table = Table(title=f"{runs} assemblies, steps inferred from the scene")
    for column in ("boundary", "precision", "recall", "delay median [s]", "hand in zone"):
        table.add_column(column, justify="right")
    for name, s in results["boundaries"].items():
        table.add_row(
            name,
            "—" if s["precision"] is None else f"{100 * s['precision']:.1f} %",
            "—" if s["recall"] is None else f"{100 * s['recall']:.1f} %",
            "—" if s["delay_s"] is None else f"{s['delay_s']['median']:.2f}",
            str(s["started_with_hand_in_zone"]),
        )
    console.print(table)
    console.print(
        f"{results['successes']}/{runs} assembled in {time.monotonic() - start:.0f} s. "
        f"Written to {out}/results.json and report.md"
    )
