"""The hand-over (`hrca.experiments.tracking.track_handover`: the bar carried 6 cm sideways
and back, turned by up to 10°) processed three ways in one run, at the same torch thread
count: the learned detector on every frame (today's path), the fast path on every frame,
and the `HoleTracker` (the fast path every K frames, tracked in between, each tracked
frame compared with a fresh detection of it, untimed).

Rates exclude rendering: "processing" is frames per second of detector / tracker time.

Run:  python benchmarks/tracking_speed.py [--threads 2] [--duration 3] [--every 10]
"""

from __future__ import annotations

import argparse
import os

#: OpenMP threads that sleep when idle instead of spinning: on cores shared with other
#: processes a spinning thread waits for a core that is busy (docs/vision.md, "Speed").
#: Set before torch loads; OMP_WAIT_POLICY=ACTIVE in the environment keeps the spin.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
import time

import numpy as np
import torch
from rich.console import Console
from rich.table import Table

from hrca.experiments.tracking import TrackingResult, track_handover
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.vision.pipeline import make_detector
from hrca.vision.tracking import HoleTracker, TrackerSettings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--duration", type=float, default=3.0, help="of each run [s]")
    parser.add_argument("--every", type=int, default=10, help="frames between detections")
    parser.add_argument("--seed", type=int, default=0, help="scene seed")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    console = Console(width=200)
    today, fast = make_detector("learned", fast=False), make_detector("learned")
    tracker = HoleTracker(fast, settings=TrackerSettings(redetect_every=args.every))
    runs = {
        "today's detector, every frame": (today, None),
        "fast detector, every frame": (fast, None),
        f"tracker (fast detector every {args.every} frames)": (fast, tracker),
    }
    console.print(
        f"{os.cpu_count()} cores visible, load {os.getloadavg()[0]:.1f}, OMP_WAIT_POLICY "
        f"{os.environ['OMP_WAIT_POLICY']}, {args.threads} "
        f"threads, {args.duration:g} s per run, scene seed {args.seed}"
    )
    table = Table(
        "run", "frames", "per frame ms (median / p95)", "processing Hz", "tracked update ms "
        "(median / p95)", "update Hz", "lost", "vs fresh mm (median / max)",
        "vs twin mm (median / max)", "all 3 holes",
    )  # fmt: skip
    for name, (detector, tracking) in runs.items():
        cell = SimCell.from_seed(args.seed)
        timed = _Timed(detector)
        with SimRGBDCamera(cell, stream(args.seed, Stream.CAMERA_NOISE)) as camera:
            detector(camera.capture())  # warm-up
            result = track_handover(cell, camera, timed, args.duration, tracking, True)
        table.add_row(name, *_row(result, timed.ms))
    console.print(table)


class _Timed:
    """A detector that keeps the latency of each call [ms]."""

    def __init__(self, detector) -> None:
        self.detector, self.ms = detector, []

    def __call__(self, frame):
        start = time.perf_counter()
        found = self.detector(frame)
        self.ms.append(1000.0 * (time.perf_counter() - start))
        return found


def _row(result: TrackingResult, ms: list[float]) -> list[str]:
    t = result.tracking
    errors = f"{1000 * result.median_error:.3f} / {1000 * result.worst_error:.3f}"
    if t is None:
        per_frame = f"{np.median(ms):.0f} / {np.percentile(ms, 95):.0f}"
        return [str(result.frames), per_frame, f"{1000.0 / np.mean(ms):.1f}", "—", "—", "—",
                "—", errors, f"{result.all_found:.0%}"]  # fmt: skip
    return [
        str(result.frames),
        f"detections {t.detect_ms_median:.0f}",
        f"{t.processing_rate:.1f}",
        f"{t.update_ms_median:.1f} / {t.update_ms_p95:.1f}",
        f"{t.update_rate:.0f}",
        str(t.lost),
        f"{1000 * t.vs_fresh_median:.3f} / {1000 * t.vs_fresh_max:.3f}",
        f"{1000 * t.vs_truth_median:.3f} / {1000 * t.vs_truth_max:.3f}",
        f"{result.all_found:.0%}",
    ]


if __name__ == "__main__":
    main()
