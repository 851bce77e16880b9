"""The folder a task run writes: run.json (the step log with timestamps, the detections, the
insertion's trajectory and forces, and the outcome; documented in docs/file-formats.md) and
insertion.png (tool position and contact force during the insertion)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hrca.assembly.search import SearchResult
from hrca.assembly.task import TaskOutcome
from hrca.geometry import Pose
from hrca.jsonfile import write_json
from hrca.vision.detections import BarFit

RUN_FORMAT = "hrca.assembly.run"


def _pose(pose: Pose | None) -> dict[str, list[float]] | None:
    return None if pose is None else pose.to_dict()


def _search(result: SearchResult) -> dict[str, Any]:
    return {
        "found": result.found,
        "T_base_hole": _pose(result.T_base_hole),
        "duration_s": result.duration,
        "distance_m": result.distance,
        "reason": result.reason,
    }


def _bar(fit: BarFit | None) -> dict[str, Any] | None:
    """The joint fit of the holes to the bar, as run.json has it."""
    if fit is None:
        return None
    return {
        "T_base_bar": _pose(fit.T_base_bar),
        "consistent": fit.consistent,
        "rms_m": fit.rms,
        "reason": fit.reason,
        "holes": [
            {
                "index": f.hole.index,
                "outlier": f.outlier,
                "reason": f.reason,
                "residual_m": f.residual,
                "radius_residual_m": f.radius_residual,
                "measured_T_base_hole": _pose(f.measured.T_base_hole),
            }
            for f in fit.holes
        ],
    }


def run_document(outcome: TaskOutcome, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The JSON form of a run (SI units, base frame, quaternions w, x, y, z).

    Parameters
    ----------
    outcome : TaskOutcome
        How the run ended.
    extra : dict, optional
        More top-level fields, written after the run's own.
    """
    detections = outcome.detections
    holes = [] if detections is None else detections.holes
    search = outcome.search
    return {
        "format": RUN_FORMAT,
        "version": 3,
        "success": outcome.success,
        "step": outcome.step.value,
        "message": outcome.message,
        "hole": outcome.hole,
        "T_base_hole": _pose(outcome.T_base_hole),
        "T_base_hole_seen": _pose(outcome.T_base_hole_seen),
        "search": None if search is None else _search(search),
        "verified": outcome.verified,
        "final_tool_pose": _pose(outcome.final_pose),
        "hold_displacement_m": outcome.hold_displacement,
        "steps": [
            {"step": r.step, "start_s": r.start, "end_s": r.end, "message": r.message}
            for r in outcome.log
        ],
        "detections": {
            "numbered": None if detections is None else detections.numbered,
            "holes": [
                {
                    "index": h.index,
                    "T_base_hole": _pose(h.T_base_hole),
                    "radius_m": h.radius,
                    "confidence": h.confidence,
                    "rms_residual_m": h.rms_residual,
                }
                for h in holes
            ],
            "misses": [] if detections is None else [m.reason for m in detections.misses],
            "bar": None if detections is None else _bar(detections.bar),
        },
        "insertion": {
            "times_s": outcome.times.tolist(),
            "commanded_m": outcome.commanded.tolist(),
            "measured_m": outcome.measured.tolist(),
            "wrench_sensor": outcome.wrenches.tolist(),
        },
        **(extra or {}),
    }


def write_run(out_dir: Path, outcome: TaskOutcome, extra: dict[str, Any] | None = None) -> None:
    """Write DIR/run.json and, if the insertion started, DIR/insertion.png.

    Parameters
    ----------
    out_dir : pathlib.Path
        The run's folder DIR (made if missing).
    outcome : TaskOutcome
        How the run ended.
    extra : dict, optional
        More top-level fields of run.json (`run_document`).

    Raises
    ------
    InvalidInputError, FileWriteError
        If run.json cannot be written there (see `hrca.jsonfile.atomic_write`).
    """
    write_json(out_dir / "run.json", run_document(outcome, extra))  # makes the folder
    if outcome.times.size:
        _plot(out_dir / "insertion.png", outcome)


def _plot(path: Path, outcome: TaskOutcome) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    t = outcome.times - outcome.times[0]
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for k, name in enumerate("xyz"):
        top.plot(t, 1000 * outcome.measured[:, k], label=f"{name} measured")
        top.plot(t, 1000 * outcome.commanded[:, k], "--", lw=0.8, label=f"{name} commanded")
    top.set_ylabel("tool position [mm]")
    top.legend(ncol=3, fontsize=7)
    bottom.plot(t, np.linalg.norm(outcome.wrenches[:, :3], axis=1), "k", lw=0.8)
    bottom.set_ylabel("contact force [N]")
    bottom.set_xlabel("time [s]")
    top.set_title(f"Insertion into hole {outcome.hole}: {outcome.message}", fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
