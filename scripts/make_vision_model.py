"""Make the shipped light hole detector (src/hrca/vision/assets/), as docs/vision.md records.

Renders the synthetic training frames (skipped where a folder already holds them) and
trains the light Mask R-CNN from scratch on 2 CPU threads, seeded:

    .venv/bin/python scripts/make_vision_model.py --data /work/data/vision --steps 3000
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from hrca.vision.dataset import labelme_files
from hrca.vision.model import SHIPPED_MODEL
from hrca.vision.synthesis import synthesize
from hrca.vision.train import TrainConfig, train

#: (seed, frames) of the training folders.
TRAINING_SETS = ((1, 500), (2, 500))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True, help="folder for the frames")
    parser.add_argument("--out", type=Path, default=SHIPPED_MODEL)
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--time-limit-min", type=float, default=None)
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")

    def rendered(done: int, total: int) -> None:
        if done % 100 == 0:
            logging.info("rendered %d/%d", done, total)

    folders = []
    for seed, n in TRAINING_SETS:
        folder = args.data / f"train{seed}"
        if not (folder.is_dir() and len(labelme_files(folder)) >= n):
            synthesize(n, seed, folder, rendered)
        folders.append(folder)
    start = time.monotonic()

    def progress(step: int, steps: int, losses: dict[str, float]) -> None:
        if step % 25 == 0:
            minutes = (time.monotonic() - start) / 60
            shown = " ".join(f"{k[5:]}={v:.3f}" for k, v in losses.items())
            logging.info("step %d/%d %.1f min %s", step, steps, minutes, shown)

    limit = None if args.time_limit_min is None else 60 * args.time_limit_min
    config = TrainConfig(steps=args.steps, seed=args.seed, time_limit_s=limit)
    result = train(folders, args.out, config, progress=progress)
    logging.info("done: %s", result)


if __name__ == "__main__":
    main()
