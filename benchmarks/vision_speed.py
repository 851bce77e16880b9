"""Per-frame latency of the hole detectors on CPU: the light MobileNetV3-FPN Mask R-CNN
(goal ≤ 150 ms on 2 cores) beside the paper's ResNet-50-FPN, on the same rendered 640 × 480
frames, at the same torch thread count.

The light model is the shipped one (its weights do not change its speed much, but its
detections, and so the mask head's work, do); the R50 is randomly initialised (no weights
ship), with its score threshold raised so that it returns no more detections than the light
model would. Timing is `hrca.vision.model.detect`: the whole inference, masks pasted into the
frame included.

Run:  python benchmarks/vision_speed.py [--threads 2] [--frames 5] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from hrca.vision.model import ModelConfig, build_model, detect, parameter_count, shipped_model
from hrca.vision.synthesis import SynthConfig, frame_seed, render_frame


def latencies(model: torch.nn.Module, frames: list[np.ndarray], repeats: int) -> np.ndarray:
    """Wall time [ms] of `detect` per frame and repeat, after one warm-up call."""
    detect(model, frames[0], 0.5)
    times = []
    for _ in range(repeats):
        for frame in frames:
            start = time.perf_counter()
            detect(model, frame, 0.5)
            times.append(1000.0 * (time.perf_counter() - start))
    return np.array(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--skip-r50", action="store_true", help="light model only")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    console = Console()
    frames = [
        render_frame(frame_seed(123, k), SynthConfig.nominal()).frame.color
        for k in range(args.frames)
    ]
    light = shipped_model()
    models = {"light (MobileNetV3-FPN, shipped)": (light.model, light.config)}
    if not args.skip_r50:
        torch.manual_seed(0)
        config = ModelConfig.resnet50()
        r50 = build_model(config).eval()
        r50.roi_heads.score_thresh = 0.99
        models["R50-FPN (paper, untrained)"] = (r50, config)
    console.print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores visible, "
        f"torch {torch.__version__}, {args.threads} threads, {args.frames} frames × "
        f"{args.repeats}"
    )
    table = Table("model", "parameters", "input", "median ms", "p90 ms", "min ms")
    for name, (model, config) in models.items():
        ms = latencies(model, frames, args.repeats)
        table.add_row(
            name,
            f"{parameter_count(model) / 1e6:.1f} M",
            f"min_size {config.min_size}",
            f"{np.median(ms):.0f}",
            f"{np.percentile(ms, 90):.0f}",
            f"{ms.min():.0f}",
        )
    console.print(table)


if __name__ == "__main__":
    main()
