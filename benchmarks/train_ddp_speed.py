"""Time per training step of the hole detector: one process against N data-parallel processes
(torchrun, DistributedDataParallel) with the same global batch, interleaved, plus the time to
read and augment one crop (each process does that itself, serially).

Three ways, the same global batch: one process with one batch (the one-process default, as
before data-parallel training); one process with ``--micro-batches N`` and all threads; N
processes with one micro-batch and threads / N each. The last two are the same run
(docs/vision.md, "Training on more than one device"), split differently. Seconds per step
come from each checkpoint's sidecar (``wall_time_s / steps_done``: the training loop without
the start-up); the start-up (imports, rendezvous, model build) is the rest of the command's
wall time. On a GPU machine each
process takes its GPU (NCCL); on CPUs gloo.

Run:  python benchmarks/train_ddp_speed.py [--data FOLDER] [--processes 2] [--batch-size 2]
          [--steps 4] [--repeats 2] [--architecture mobilenet_v3_fpn]
(without --data it renders 12 synthetic frames into a temporary folder)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from hrca.vision.augmentation import Augment
from hrca.vision.dataset import HoleDataset
from hrca.vision.distributed import torchrun_command


def run(command: list[str], out: Path) -> tuple[float, float]:
    """(wall time of the command [s], training seconds per step from the sidecar)."""
    env = os.environ | {"OMP_WAIT_POLICY": "PASSIVE"}
    start = time.monotonic()
    result = subprocess.run(command, capture_output=True, text=True, env=env, check=False)
    wall = time.monotonic() - start
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{result.stderr[-3000:]}")
    training = json.loads(out.with_suffix(".json").read_text())["training"]
    return wall, training["wall_time_s"] / training["steps_done"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--batch-size", type=int, default=2, help="per process")
    parser.add_argument("--steps", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=os.cpu_count() or 1, help="in all")
    parser.add_argument("--architecture", default="mobilenet_v3_fpn")
    args = parser.parse_args()
    console = Console(width=130)
    with tempfile.TemporaryDirectory(prefix="hrca-ddp-speed-") as scratch:
        data = args.data
        if data is None:
            import hrca.sim  # noqa: F401  (before mujoco: the headless GL backend)
            from hrca.vision.synthesis import synthesize

            data = Path(scratch) / "frames"
            synthesize(12, 31, data)
        dataset = HoleDataset([data], Augment(), seed=0)
        start = time.monotonic()
        reads = min(len(dataset), 24)
        for i in range(reads):
            dataset[i]
        read_ms = 1000.0 * (time.monotonic() - start) / reads
        n = args.processes
        common = [
            *("--data", str(data), "--architecture", args.architecture, "--sampling", "epochs"),
            f"--steps={args.steps}",
            f"--batch-size={args.batch_size}",
            "--checkpoint-every=0",
        ]
        single = [
            *("--data", str(data), "--architecture", args.architecture, "--sampling", "random"),
            f"--steps={args.steps}",
            f"--batch-size={n * args.batch_size}",
            "--checkpoint-every=0",
            f"--threads={args.threads}",
        ]
        ways = {
            f"1 process, one batch of {n * args.batch_size} (as before), {args.threads} "
            "threads": lambda out: [
                *(sys.executable, "-m", "hrca.vision.train", *single, "--out", str(out))
            ],
            f"1 process × {n} micro-batches, {args.threads} threads": lambda out: [
                *(sys.executable, "-m", "hrca.vision.train", *common, "--out", str(out)),
                f"--micro-batches={n}",
                f"--threads={args.threads}",
            ],
            f"{n} processes (torchrun), {max(1, args.threads // n)} threads each": lambda out: (
                torchrun_command(
                    n,
                    "hrca.vision.train",
                    [*common, "--out", str(out), f"--threads={max(1, args.threads // n)}"],
                )
            ),
        }
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in ways}
        for repeat in range(args.repeats):  # interleaved
            for k, (name, command) in enumerate(ways.items()):
                out = Path(scratch) / f"m{repeat}_{k}.safetensors"
                times[name].append(run(command(out), out))
    load = os.getloadavg()
    console.print(
        f"{os.cpu_count()} cores, load {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1/5/15 "
        f"min); {args.architecture}, global batch {n * args.batch_size} crops, {args.steps} "
        f"steps × {args.repeats} repeats; reading + augmenting one crop: {read_ms:.0f} ms"
    )
    table = Table("how", "s per step (median)", "s per step (all)", "start-up s (median)")
    for name, pairs in times.items():
        walls, steps = np.array(pairs).T
        table.add_row(
            name,
            f"{np.median(steps):.2f}",
            " ".join(f"{s:.2f}" for s in steps),
            f"{np.median(walls - steps * args.steps):.1f}",
        )
    console.print(table)


if __name__ == "__main__":
    main()
