"""Per-frame latency of the learned hole detector on CPU, the whole-frame path (the shipped
proposal counts) beside the fast path (`make_detector("learned")`, the default: the
region above the table, fewer proposals, batch norms folded), on the same fresh rendered
frames, interleaved, at the same torch thread count; with the recall, precision and mask
IoU of each against the frames' labels and the 3-D centre error of each against the twin's
truth. The paper's
ResNet-50-FPN (untrained: no weights ship) is timed on the whole frame for scale (--r50).

Latency is the whole detector call (model, masks pasted into the frame, the 3-D fit and the
joint bar fit); "model" is `hrca.vision.model.detect` alone. "CPU ms" is the process's CPU
time per call (all threads): on a machine shared with others it moves less than the wall
time, and at --threads 1 it is the single-core latency of a free core.

Run:  python benchmarks/vision_speed.py [--threads 2] [--frames 8] [--repeats 2] [--wide]
"""

from __future__ import annotations

import argparse
import os

#: OpenMP threads that sleep when idle instead of spinning: on cores shared with other
#: processes a spinning thread waits for a core that is busy (docs/vision.md, "Speed").
#: Set before torch loads; OMP_WAIT_POLICY=ACTIVE in the environment keeps the spin.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import platform
import time

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from hrca.vision.evaluate import match
from hrca.vision.model import ModelConfig, build_model, detect, parameter_count
from hrca.vision.pipeline import LearnedHoleDetector, make_detector
from hrca.vision.synthesis import SynthConfig, frame_seed, render_frame

#: Scenes never used in training (the shipped model's data: docs/vision.md).
SEED = 9_100_017


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=2, help="timed calls per frame and path")
    parser.add_argument("--wide", action="store_true", help="the training variety of scenes")
    parser.add_argument("--r50", action="store_true", help="also time the untrained R50-FPN")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    console = Console(width=200)
    config = SynthConfig() if args.wide else SynthConfig.nominal()
    samples = [render_frame(frame_seed(SEED, k), config) for k in range(args.frames)]
    paths: dict[str, LearnedHoleDetector] = {
        "whole frame (300/100/20 proposals)": make_detector("learned", fast=False),
        "fast (region above the table, 100/30/10, BN folded)": make_detector("learned"),
    }
    console.print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores visible, "
        f"load {os.getloadavg()[0]:.1f}, OMP_WAIT_POLICY {os.environ['OMP_WAIT_POLICY']}, "
        f"torch {torch.__version__}, {args.threads} threads, "
        f"{args.frames} fresh {'wide' if args.wide else 'nominal'} frames (seed {SEED}) × "
        f"{args.repeats}"
    )
    for detector in paths.values():  # warm-up
        detector(samples[0].frame)
    stats = {name: _Stats() for name in paths}
    for sample in samples:
        truth_masks = np.array([i.mask for i in sample.annotation.instances()], dtype=bool)
        truth_masks = truth_masks.reshape(-1, *sample.frame.color.shape[:2])
        truth_poses = sample.scene.hole_poses()
        for _ in range(args.repeats):
            for name, detector in paths.items():  # interleaved
                stats[name].time(detector, sample.frame)
        for name, detector in paths.items():
            stats[name].score(detector, sample.frame, truth_masks, truth_poses)
    table = Table(
        "path", "median ms", "p95 ms", "CPU ms median", "model median ms", "region px",
        "recall", "precision", "mean IoU (min)", "3-D error median / max mm", "all 3 holes",
    )  # fmt: skip
    for name, s in stats.items():
        table.add_row(name, *s.row())
    console.print(table)
    if args.r50:
        torch.manual_seed(0)
        r50 = build_model(ModelConfig.resnet50()).eval()
        r50.roi_heads.score_thresh = 0.99
        detect(r50, samples[0].frame.color)
        ms = []
        for sample in samples[: min(3, len(samples))]:
            start = time.perf_counter()
            detect(r50, sample.frame.color, 0.5)
            ms.append(1000.0 * (time.perf_counter() - start))
        console.print(
            f"R50-FPN (paper, untrained, {parameter_count(r50) / 1e6:.1f} M parameters), "
            f"whole frame: median {np.median(ms):.0f} ms"
        )


class _Stats:
    """Timings and scores of one path."""

    def __init__(self) -> None:
        self.ms: list[float] = []
        self.cpu_ms: list[float] = []
        self.model_ms: list[float] = []
        self.areas: list[int] = []
        self.holes = self.detections = 0
        self.ious: list[float] = []
        self.errors: list[float] = []
        self.complete: list[bool] = []

    def time(self, detector: LearnedHoleDetector, frame) -> None:
        start, cpu = time.perf_counter(), time.process_time()
        detector(frame)
        self.ms.append(1000.0 * (time.perf_counter() - start))
        self.cpu_ms.append(1000.0 * (time.process_time() - cpu))
        region = detector.region_of(frame)
        start = time.perf_counter()
        detect(detector.model, frame.color, detector.score_threshold, region)
        self.model_ms.append(1000.0 * (time.perf_counter() - start))

    def score(self, detector: LearnedHoleDetector, frame, truth_masks, truth_poses) -> None:
        region = detector.region_of(frame)
        h, w = frame.color.shape[:2]
        u0, v0, u1, v1 = (0, 0, w, h) if region is None else region
        self.areas.append((u1 - u0) * (v1 - v0))
        found = detect(detector.model, frame.color, detector.score_threshold, region)
        predicted = np.array([d.mask for d in found], dtype=bool).reshape(-1, h, w)
        self.holes += len(truth_masks)
        self.detections += len(found)
        self.ious.extend(iou for _, _, iou in match(truth_masks, predicted))
        holes = detector.detect(frame, region).by_index()
        for i, hole in holes.items():
            if hole.T_base_hole is not None and i < len(truth_poses):
                self.errors.append(
                    float(np.linalg.norm(hole.T_base_hole.position - truth_poses[i].position))
                )
        self.complete.append(len(holes) == len(truth_poses))

    def row(self) -> list[str]:
        ms, model = np.array(self.ms), np.array(self.model_ms)
        errors = 1000.0 * np.array(self.errors or [np.nan])
        return [
            f"{np.median(ms):.0f}",
            f"{np.percentile(ms, 95):.0f}",
            f"{np.median(self.cpu_ms):.0f}",
            f"{np.median(model):.0f}",
            f"{np.median(self.areas) / 1000:.0f} k",
            f"{len(self.ious) / max(self.holes, 1):.3f}",
            f"{len(self.ious) / max(self.detections, 1):.3f}",
            f"{np.mean(self.ious):.3f} ({np.min(self.ious):.3f})" if self.ious else "—",
            f"{np.median(errors):.3f} / {np.max(errors):.3f}",
            f"{np.mean(self.complete):.0%}",
        ]


if __name__ == "__main__":
    main()
