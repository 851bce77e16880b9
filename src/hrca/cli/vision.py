"""The hole detector's tools: ``hrca vision synth|train|eval``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer
from rich.table import Table

from hrca.cli.app import checked, clean_errors, console, score_threshold, vision_app

if TYPE_CHECKING:
    from hrca.vision.model import ModelConfig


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

    with clean_errors(), Progress(console=console) as bar:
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
    nproc_per_node: Annotated[
        int,
        typer.Option(
            "--nproc-per-node",
            min=1,
            help="Processes (one per GPU, or CPU cores shared): torchrun, data-parallel.",
        ),
    ] = 1,
) -> None:
    """Train a Mask R-CNN hole detector on labelme folders (from scratch, or from --init);
    with --nproc-per-node N as N data-parallel processes (python -m hrca.vision.train under
    torchrun, each with its share of every step's batch: docs/vision.md)."""
    if nproc_per_node > 1:
        _train_with_torchrun(nproc_per_node, data, out, steps, architecture, init, seed)
        return
    from dataclasses import replace

    from rich.progress import Progress

    from hrca.vision.train import TrainConfig, train

    with clean_errors():
        model_config = _model_config(architecture)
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


def _model_config(architecture: str) -> ModelConfig:
    """The light architectures as named, the R50 as `ModelConfig.resnet50` (its anchors)."""
    from hrca.vision.model import ModelConfig

    if architecture == "resnet50_fpn":
        return ModelConfig.resnet50()
    return ModelConfig(architecture=architecture)


def _train_with_torchrun(
    processes: int,
    data: list[Path],
    out: Path,
    steps: int,
    architecture: str,
    init: Path | None,
    seed: int,
) -> None:
    import os
    import subprocess

    from hrca.vision.distributed import torchrun_command

    with clean_errors():
        _model_config(architecture)  # refused here, not in each process
    arguments = [a for folder in data for a in ("--data", str(folder))]
    arguments += ["--out", str(out), f"--steps={steps}", f"--seed={seed}"]
    arguments += ["--architecture", architecture, *(() if init is None else ("--init", str(init)))]
    arguments.append(f"--threads={max(1, (os.cpu_count() or 1) // processes)}")
    command = torchrun_command(processes, "hrca.vision.train", arguments)
    console.print(f"Training with {processes} processes: {' '.join(command)}")
    code = subprocess.run(command, check=False).returncode
    if code != 0:
        console.print(f"[red]torchrun exited with {code}[/red]")
        raise typer.Exit(code)
    console.print(f"Checkpoint: {out.with_suffix('.safetensors')}")


@vision_app.command("eval")
def vision_eval(
    data: Annotated[list[Path], typer.Option("--data", help="labelme folders (repeatable).")],
    model: Annotated[
        Path | None, typer.Option(help="Checkpoint (default: the shipped light model).")
    ] = None,
    score: Annotated[
        float, typer.Option(callback=checked(score_threshold), help="Score threshold, in [0, 1].")
    ] = 0.5,
) -> None:
    """Mask AP (pycocotools), recall and precision at IoU 0.5, mask IoU, centre error and
    latency of a detector on labelme folders."""
    from hrca.vision.evaluate import evaluate
    from hrca.vision.model import SHIPPED_MODEL

    with clean_errors(), console.status("evaluating"):
        result = evaluate(model or SHIPPED_MODEL, data, score)
    table = Table(title=f"{result.frames} frames, {result.holes} holes")
    table.add_column("measure")
    table.add_column("value", justify="right")
    for key, value in result.to_dict().items():
        table.add_row(key, f"{value:.4g}" if isinstance(value, float) else str(value))
    console.print(table)
