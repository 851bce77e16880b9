"""Training of the hole detector on labelme folders (synthetic or real), seeded, on CPU or,
launched by torchrun, data-parallel on several processes (``python -m hrca.vision.train``).

`train` steps AdamW with a linear warm-up and a cosine decay, and writes the checkpoint
(safetensors + JSON sidecar, `hrca.vision.model.save_model`) every
`TrainConfig.checkpoint_every` steps and at the end, so an interrupted run leaves a usable
model. With the same data, seed, configuration and thread count, a run on the same machine
repeats.

Batches come from one of two samplers (`TrainConfig.sampling`):

- ``"random"`` (one process only): each step draws its augmented crops
  (`hrca.vision.augmentation.Augment`) at random with replacement from one generator.
- ``"epochs"``: seeded shuffled passes over the data; torch's `DistributedSampler` gives each
  of the world's processes (`hrca.vision.distributed.World`) its disjoint share. A step's
  global batch (processes × `micro_batches` × `batch_size` images) is split into *shards*
  of `batch_size` images; shard k = micro-batch × processes + rank has its own augmentation
  generator and seeds torch (the Mask R-CNN's anchor and RoI sampling) per step from (seed,
  k, step), and the gradient is the mean over the shards (DistributedDataParallel averages
  over processes, `micro_batches` accumulate in a process). The run so depends on the
  global batch, not on how it is split: 2 processes × 1 micro-batch train as 1 process × 2
  micro-batches, up to float rounding.

The learning rate is per step as configured, whatever the number of processes: a run is
defined by its global batch and schedule, not by the machine it runs on (docs/vision.md
"Training on more than one device" on scaling it with the batch).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DistributedSampler

from hrca.errors import HrcaError, InvalidInputError
from hrca.files import atomic_write
from hrca.vision.augmentation import Augment
from hrca.vision.dataset import HoleDataset, collate
from hrca.vision.distributed import (
    World,
    active,
    any_rank,
    mean_over_ranks,
    process_group,
)
from hrca.vision.model import (
    ARCHITECTURES,
    ModelConfig,
    build_model,
    load_init,
    parameter_count,
    save_model,
)

log = logging.getLogger(__name__)

#: progress(step, steps, losses): after each step, with the step's losses by name.
TrainProgress = Callable[[int, int, dict[str, float]], None]

SAMPLINGS = ("random", "epochs")


@dataclass(frozen=True)
class TrainConfig:
    """How to train.

    Attributes
    ----------
    steps : int
        Optimiser steps.
    batch_size : int
        Images per micro-batch and process (a shard).
    learning_rate : float
        Peak AdamW learning rate (per step: not scaled with the number of processes).
    weight_decay : float
        AdamW weight decay.
    warmup : int
        Steps of linear warm-up from 1 % of the peak.
    final_fraction : float
        The cosine decay ends at this fraction of the peak.
    clip : float
        Gradient norm clip.
    seed : int
        Seed of the initial weights (the same on every process), the sampling order and
        the augmentation.
    threads : int
        torch CPU threads (per process).
    checkpoint_every : int
        Steps between checkpoints (0: only at the end).
    time_limit_s : float or None
        Stop early after this wall time [s] (the sidecar records the steps done).
    augment : Augment
        Random changes of the training images.
    sampling : str
        "random" (with replacement, one process) or "epochs" (shuffled passes, sharded over
        processes; needed for more than one).
    micro_batches : int
        Micro-batches per step and process, their gradients accumulated (a larger global
        batch than fits in memory at once).
    """

    steps: int = 6000
    batch_size: int = 4
    learning_rate: float = 1e-3
    weight_decay: float = 1e-4
    warmup: int = 200
    final_fraction: float = 0.02
    clip: float = 5.0
    seed: int = 0
    threads: int = 2
    checkpoint_every: int = 500
    time_limit_s: float | None = None
    augment: Augment = field(default_factory=Augment)
    sampling: str = "random"
    micro_batches: int = 1

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "threads", "micro_batches"):
            if getattr(self, name) < 1:
                raise InvalidInputError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        if not self.learning_rate > 0.0 or self.warmup < 0 or self.checkpoint_every < 0:
            raise InvalidInputError("learning_rate must be > 0, warmup and checkpoint_every ≥ 0")
        if self.sampling not in SAMPLINGS:
            raise InvalidInputError(
                f"sampling must be one of {list(SAMPLINGS)}, got {self.sampling!r}"
            )

    def learning_rate_at(self, step: int) -> float:
        """Learning rate of step `step` (0-based)."""
        if step < self.warmup:
            return self.learning_rate * (0.01 + 0.99 * step / self.warmup)
        span = max(self.steps - self.warmup, 1)
        cosine = 0.5 * (1.0 + math.cos(math.pi * min(step - self.warmup, span) / span))
        return self.learning_rate * (self.final_fraction + (1.0 - self.final_fraction) * cosine)


@dataclass(frozen=True)
class TrainResult:
    """What a training run did: the checkpoint (written by rank 0), steps done, wall time [s]
    and the mean losses of the last 100 steps (averaged over the processes)."""

    path: Path
    steps: int
    wall_time_s: float
    final_losses: dict[str, float]


def shard_seed(seed: int, shard: int, step: int | None = None) -> int:
    """The seed of shard `shard`'s randomness under "epochs" sampling: its augmentation
    generator (`step` None) or torch's generator at step `step` (0-based); a 63-bit integer
    from ``SeedSequence(seed, spawn_key=(shard,) or (shard, step))``."""
    key = (shard,) if step is None else (shard, step)
    state = np.random.SeedSequence(seed, spawn_key=key).generate_state(1, np.uint64)[0]
    return int(state >> np.uint64(1))


def train(
    data: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    config: TrainConfig | None = None,
    model_config: ModelConfig | None = None,
    init: str | os.PathLike | None = None,
    progress: TrainProgress | None = None,
    init_prefix: str = "",
    world: World | None = None,
    trace: str | os.PathLike | None = None,
) -> TrainResult:
    """Train a hole detector on labelme folders and write its checkpoint.

    Run by every process of a torchrun launch, it joins the process group (unless the caller
    has), trains the model wrapped in DistributedDataParallel, and leaves the group after a
    barrier; only rank 0 writes checkpoints, logs and calls `progress`.

    Parameters
    ----------
    data : sequence of str or Path
        Folders of labelme files (e.g. written by `hrca.vision.synthesis.synthesize`).
    out : str or Path
        Checkpoint path (.safetensors; the sidecar gets .json).
    config : TrainConfig, optional
        Optimisation (default `TrainConfig()`).
    model_config : ModelConfig, optional
        Architecture (default: the light model).
    init : str or Path, optional
        Local weights to start from (`hrca.vision.model.load_init`).
    progress : callable, optional
        ``progress(step, steps, losses)`` after each step (rank 0 only).
    init_prefix : str
        Prefix of the model's names for the tensors of `init` (e.g. "backbone.body." for
        ImageNet backbone weights).
    world : World, optional
        This process (default: `World.from_environment()`, a world of one without torchrun).
    trace : str or Path, optional
        A folder where each rank writes ``rank{R}.npz`` at the end: ``indices`` (steps,
        micro_batches, batch_size) int64, the dataset indices it read; ``shards``
        (micro_batches,) int64; ``parameters`` and ``gradient`` (P,) float32, the parameters
        after the last step and its gradient (averaged and clipped, zero where a parameter
        has none), in ``model.parameters()`` order. For checks of the sharding and of the
        gradient averaging.

    Raises
    ------
    FileFormatError
        If a folder holds no labelme files, a file is broken, or `init` does not fit.
    InvalidInputError
        If more than one process is asked to sample "random"ly, or the data hold fewer
        images per process than a step needs under "epochs" sampling.
    """
    config = config or TrainConfig()
    model_config = model_config or ModelConfig()
    world = world or World.from_environment()
    if world.size > 1 and config.sampling != "epochs":
        raise InvalidInputError(
            f"{world.size} processes need sampling 'epochs' (a disjoint share each), got "
            f"{config.sampling!r}"
        )
    joined = process_group(world) if world.launched and not active() else contextlib.nullcontext()
    with joined:
        return _train(data, out, config, model_config, init, progress, init_prefix, world, trace)


def _train(
    data: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    config: TrainConfig,
    model_config: ModelConfig,
    init: str | os.PathLike | None,
    progress: TrainProgress | None,
    init_prefix: str,
    world: World,
    trace: str | os.PathLike | None,
) -> TrainResult:
    device = world.device()
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)  # the same initial weights on every rank
    sharded = config.sampling == "epochs"
    shards = [m * world.size + world.rank for m in range(config.micro_batches)]
    if sharded:
        datasets = [
            HoleDataset(data, config.augment, seed=shard_seed(config.seed, k)) for k in shards
        ]
    else:
        datasets = [HoleDataset(data, config.augment, seed=config.seed)] * config.micro_batches
    batches = (
        _epoch_batches(len(datasets[0]), config, world)
        if sharded
        else _random_batches(len(datasets[0]), config)
    )
    model = build_model(model_config)
    if init is not None:
        load_init(model, init, init_prefix)
    model.to(device)
    model.train()
    # Every parameter of the Mask R-CNN gets a gradient in each training step (the mask head
    # too when a batch has no positive RoI: its loss is then 0 × logits), so DDP needs no
    # search for unused parameters.
    net: torch.nn.Module = (
        DistributedDataParallel(model, device_ids=[device.index] if device.type == "cuda" else None)
        if active()
        else model
    )
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    record = {
        "data": [str(d) for d in data],
        "images": len(datasets[0]),
        "config": asdict(config),
        "processes": world.size,
        "global_batch": world.size * config.micro_batches * config.batch_size,
        "device": device.type,
        "init": None if init is None else str(init),
        "init_prefix": init_prefix,
        "parameters": parameter_count(model),
        "torch": torch.__version__,
    }
    recent: list[dict[str, float]] = []
    read: list[list[list[int]]] = []
    start = time.monotonic()
    step = 0
    path = Path(out).with_suffix(".safetensors")
    while step < config.steps:
        micro = next(batches)
        for group in optimizer.param_groups:
            group["lr"] = config.learning_rate_at(step)
        optimizer.zero_grad(set_to_none=True)
        sums: dict[str, float] = {}
        for m, indices in enumerate(micro):
            if sharded:
                torch.manual_seed(shard_seed(config.seed, shards[m], step))
            images, targets = collate([datasets[m][i] for i in indices])
            images = [image.to(device) for image in images]
            targets = [{k: v.to(device) for k, v in t.items()} for t in targets]
            last = m == len(micro) - 1
            with contextlib.nullcontext() if last or net is model else net.no_sync():
                losses = net(images, targets)
                (sum(losses.values()) / len(micro)).backward()
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.clip)
        optimizer.step()
        step += 1
        values = mean_over_ranks({k: v / len(micro) for k, v in sums.items()}, device)
        recent = [*recent[-99:], values]
        if trace is not None:
            read.append(micro)
        if progress is not None and world.main:
            progress(step, config.steps, values)
        elapsed = time.monotonic() - start
        out_of_time = config.time_limit_s is not None and any_rank(
            elapsed > config.time_limit_s, device
        )
        if world.main and (
            (config.checkpoint_every and step % config.checkpoint_every == 0) or out_of_time
        ):
            path = _save(out, model, model_config, record, step, elapsed, recent)
        if out_of_time:
            if world.main:
                log.info("time limit reached after %d of %d steps", step, config.steps)
            break
    elapsed = time.monotonic() - start
    if world.main:
        path = _save(out, model, model_config, record, step, elapsed, recent)
    if trace is not None:
        _write_trace(Path(trace) / f"rank{world.rank}.npz", model, read, shards)
    return TrainResult(path, step, elapsed, _mean(recent))


def _random_batches(images: int, config: TrainConfig) -> Iterator[list[list[int]]]:
    """Each step's micro-batches, drawn with replacement from one generator."""
    order = np.random.default_rng(config.seed)
    b = config.batch_size
    while True:
        draw = [int(i) for i in order.integers(images, size=b * config.micro_batches)]
        yield [draw[m * b : (m + 1) * b] for m in range(config.micro_batches)]


def _epoch_batches(images: int, config: TrainConfig, world: World) -> Iterator[list[list[int]]]:
    """Each step's micro-batches of this rank: shuffled passes (seeded by the training seed,
    one order per epoch), rank r taking every size-th index from r (`DistributedSampler`),
    a step the next micro_batches × batch_size of them, micro-batch m every micro_batches-th
    from m; incomplete steps at an epoch's end are dropped."""
    sampler = DistributedSampler(
        range(images), num_replicas=world.size, rank=world.rank, shuffle=True, seed=config.seed
    )
    per_step = config.micro_batches * config.batch_size
    if len(sampler) < per_step:
        raise InvalidInputError(
            f"a step needs {per_step} images per process (micro_batches {config.micro_batches}"
            f" × batch_size {config.batch_size}), but {images} images over {world.size} "
            f"process(es) give {len(sampler)} each"
        )
    return _passes(sampler, per_step, config.micro_batches)


def _passes(
    sampler: DistributedSampler, per_step: int, micro_batches: int
) -> Iterator[list[list[int]]]:
    epoch = 0
    while True:
        sampler.set_epoch(epoch)
        local = list(sampler)
        for j in range(len(local) // per_step):
            chunk = local[j * per_step : (j + 1) * per_step]
            yield [chunk[m::micro_batches] for m in range(micro_batches)]
        epoch += 1


def _write_trace(
    path: Path, model: torch.nn.Module, read: list[list[list[int]]], shards: list[int]
) -> None:
    parameters = [p.detach().to("cpu", torch.float32).reshape(-1) for p in model.parameters()]
    gradient = [
        torch.zeros(p.numel())
        if p.grad is None
        else p.grad.detach().to("cpu", torch.float32).reshape(-1)
        for p in model.parameters()
    ]
    with atomic_write(path) as temporary, temporary.open("wb") as handle:
        np.savez(
            handle,
            indices=np.asarray(read, dtype=np.int64),
            shards=np.asarray(shards, dtype=np.int64),
            parameters=torch.cat(parameters).numpy(),
            gradient=torch.cat(gradient).numpy(),
        )


def _mean(recent: list[dict[str, float]]) -> dict[str, float]:
    return {k: float(np.mean([r[k] for r in recent])) for k in recent[0]} if recent else {}


def _save(
    out: str | os.PathLike,
    model: torch.nn.Module,
    model_config: ModelConfig,
    record: dict,
    step: int,
    elapsed: float,
    recent: list[dict[str, float]],
) -> Path:
    training = {**record, "steps_done": step, "wall_time_s": elapsed, "losses": _mean(recent)}
    path = save_model(out, model, model_config, training, half=True)
    log.info("step %d: checkpoint %s", step, path)
    return path


def _arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    defaults = TrainConfig()
    parser = argparse.ArgumentParser(
        prog="python -m hrca.vision.train",
        description="Train the hole detector on labelme folders; run it under torchrun "
        "(torchrun --standalone --nproc-per-node N -m hrca.vision.train ...) for N processes.",
    )
    add = parser.add_argument
    add("--data", type=Path, action="append", required=True, help="labelme folder (repeatable)")
    add("--out", type=Path, default=Path("out/vision/model.safetensors"), help="checkpoint")
    add("--steps", type=int, default=3000, help="optimiser steps")
    add("--batch-size", type=int, default=defaults.batch_size, help="images per process")
    add("--micro-batches", type=int, default=1, help="accumulated micro-batches per step")
    add("--learning-rate", type=float, default=defaults.learning_rate, help="peak AdamW rate")
    add("--warmup", type=int, default=defaults.warmup, help="warm-up steps")
    add("--seed", type=int, default=0, help="seed of weights, order and augmentation")
    add("--threads", type=int, default=defaults.threads, help="torch CPU threads per process")
    add("--checkpoint-every", type=int, default=defaults.checkpoint_every, help="steps")
    add("--time-limit-min", type=float, default=None, help="stop after this many minutes")
    add("--crop", type=int, default=defaults.augment.crop, help="training crop side [px]")
    add(
        "--sampling",
        choices=SAMPLINGS,
        default=None,
        help="'random' (with replacement) or 'epochs' (sharded passes); default: 'epochs' "
        "under torchrun, else 'random'",
    )
    add("--architecture", choices=ARCHITECTURES, default=None, help="default mobilenet_v3_fpn")
    add("--model-config", type=Path, default=None, help="JSON of ModelConfig fields")
    add("--init", type=Path, default=None, help="local weights to start from (e.g. COCO)")
    add("--init-prefix", default="", help="model name prefix of the --init tensors")
    add("--trace", type=Path, default=None, help="folder for each rank's rank{R}.npz")
    return parser.parse_args(argv)


def _model_config(args: argparse.Namespace) -> ModelConfig:
    fields = {}
    if args.model_config is not None:
        try:
            fields = json.loads(args.model_config.read_text())
        except (OSError, ValueError) as error:
            raise InvalidInputError(f"--model-config {args.model_config}: {error}") from error
    if args.architecture == "resnet50_fpn" and not fields:
        return ModelConfig.resnet50()
    if args.architecture is not None:
        fields["architecture"] = args.architecture
    try:
        return ModelConfig.from_dict(fields)
    except TypeError as error:
        raise InvalidInputError(f"--model-config {args.model_config}: {error}") from error


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hrca.vision.train``, alone or as each process of a torchrun launch;
    returns the exit status (rank 0 logs progress to stderr, the others only warnings)."""
    args = _arguments(argv)
    world = World.from_environment()
    logging.basicConfig(
        level=logging.INFO if world.main else logging.WARNING,
        format=f"%(asctime)s rank {world.rank}/{world.size} %(message)s",
    )
    try:
        config = TrainConfig(
            steps=args.steps,
            batch_size=args.batch_size,
            micro_batches=args.micro_batches,
            learning_rate=args.learning_rate,
            warmup=args.warmup,
            seed=args.seed,
            threads=args.threads,
            checkpoint_every=args.checkpoint_every,
            time_limit_s=None if args.time_limit_min is None else 60.0 * args.time_limit_min,
            augment=replace(Augment(), crop=args.crop),
            sampling=args.sampling or ("epochs" if world.launched else "random"),
        )
        start = time.monotonic()

        def logged(step: int, steps: int, losses: dict[str, float]) -> None:
            if step % 25 == 0 or step == steps:
                shown = " ".join(f"{k.removeprefix('loss_')}={v:.3f}" for k, v in losses.items())
                log.info(
                    "step %d/%d %.1f min %s", step, steps, (time.monotonic() - start) / 60, shown
                )

        result = train(
            args.data,
            args.out,
            config,
            _model_config(args),
            args.init,
            logged,
            args.init_prefix,
            world,
            args.trace,
        )
    except HrcaError as error:
        log.error("%s", error)
        return 2
    if world.main:
        log.info(
            "%d steps in %.1f min; checkpoint %s",
            result.steps,
            result.wall_time_s / 60,
            result.path,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
