"""Training of the hole detector on labelme folders (synthetic or real), seeded, on CPU.

`train` draws augmented crops (`hrca.vision.augmentation.Augment`) at random with replacement,
steps AdamW with a linear warm-up and a cosine decay, and writes the checkpoint (safetensors
+ JSON sidecar, `hrca.vision.model.save_model`) every `TrainConfig.checkpoint_every` steps
and at the end, so an interrupted run leaves a usable model. With the same data, seed,
configuration and thread count, a run on the same machine repeats.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from hrca.errors import InvalidInputError
from hrca.vision.augmentation import Augment
from hrca.vision.dataset import HoleDataset, collate
from hrca.vision.model import ModelConfig, build_model, load_init, parameter_count, save_model

log = logging.getLogger(__name__)

#: progress(step, steps, losses): after each step, with the step's losses by name.
TrainProgress = Callable[[int, int, dict[str, float]], None]


@dataclass(frozen=True)
class TrainConfig:
    """How to train.

    Attributes
    ----------
    steps : int
        Optimiser steps.
    batch_size : int
        Images per step.
    learning_rate : float
        Peak AdamW learning rate.
    weight_decay : float
        AdamW weight decay.
    warmup : int
        Steps of linear warm-up from 1 % of the peak.
    final_fraction : float
        The cosine decay ends at this fraction of the peak.
    clip : float
        Gradient norm clip.
    seed : int
        Seed of the initial weights, the sampling order and the augmentation.
    threads : int
        torch CPU threads.
    checkpoint_every : int
        Steps between checkpoints (0: only at the end).
    time_limit_s : float or None
        Stop early after this wall time [s] (the sidecar records the steps done).
    augment : Augment
        Random changes of the training images.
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

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "threads"):
            if getattr(self, name) < 1:
                raise InvalidInputError(f"{name} must be ≥ 1, got {getattr(self, name)}")
        if not self.learning_rate > 0.0 or self.warmup < 0 or self.checkpoint_every < 0:
            raise InvalidInputError("learning_rate must be > 0, warmup and checkpoint_every ≥ 0")

    def learning_rate_at(self, step: int) -> float:
        """Learning rate of step `step` (0-based)."""
        if step < self.warmup:
            return self.learning_rate * (0.01 + 0.99 * step / self.warmup)
        span = max(self.steps - self.warmup, 1)
        cosine = 0.5 * (1.0 + math.cos(math.pi * min(step - self.warmup, span) / span))
        return self.learning_rate * (self.final_fraction + (1.0 - self.final_fraction) * cosine)


@dataclass(frozen=True)
class TrainResult:
    """What a training run did: the checkpoint, steps done, wall time [s] and the mean
    losses of the last 100 steps."""

    path: Path
    steps: int
    wall_time_s: float
    final_losses: dict[str, float]


def train(
    data: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    config: TrainConfig | None = None,
    model_config: ModelConfig | None = None,
    init: str | os.PathLike | None = None,
    progress: TrainProgress | None = None,
    init_prefix: str = "",
) -> TrainResult:
    """Train a hole detector on labelme folders and write its checkpoint.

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
        ``progress(step, steps, losses)`` after each step.
    init_prefix : str
        Prefix of the model's names for the tensors of `init` (e.g. "backbone.body." for
        ImageNet backbone weights).

    Raises
    ------
    FileFormatError
        If a folder holds no labelme files, a file is broken, or `init` does not fit.
    """
    config = config or TrainConfig()
    model_config = model_config or ModelConfig()
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    dataset = HoleDataset(data, config.augment, seed=config.seed)
    model = build_model(model_config)
    if init is not None:
        load_init(model, init, init_prefix)
    model.train()
    optimizer = torch.optim.AdamW(
        model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay
    )
    order = np.random.default_rng(config.seed)
    record = {
        "data": [str(d) for d in data],
        "images": len(dataset),
        "config": asdict(config),
        "init": None if init is None else str(init),
        "init_prefix": init_prefix,
        "parameters": parameter_count(model),
        "torch": torch.__version__,
    }
    recent: list[dict[str, float]] = []
    start = time.monotonic()
    step = 0
    path = Path(out)
    while step < config.steps:
        batch = [dataset[int(i)] for i in order.integers(len(dataset), size=config.batch_size)]
        images, targets = collate(batch)
        for group in optimizer.param_groups:
            group["lr"] = config.learning_rate_at(step)
        losses = model(images, targets)
        total = sum(losses.values())
        optimizer.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.clip)
        optimizer.step()
        step += 1
        values = {k: float(v.detach()) for k, v in losses.items()}
        recent = [*recent[-99:], values]
        if progress is not None:
            progress(step, config.steps, values)
        elapsed = time.monotonic() - start
        out_of_time = config.time_limit_s is not None and elapsed > config.time_limit_s
        if (config.checkpoint_every and step % config.checkpoint_every == 0) or out_of_time:
            path = _save(out, model, model_config, record, step, elapsed, recent)
        if out_of_time:
            log.info("time limit reached after %d of %d steps", step, config.steps)
            break
    elapsed = time.monotonic() - start
    path = _save(out, model, model_config, record, step, elapsed, recent)
    return TrainResult(path, step, elapsed, _mean(recent))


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
