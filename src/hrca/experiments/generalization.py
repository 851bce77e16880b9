"""The paper's generalisation experiment in the twin: one demonstration at one bar placement,
then trials with the bar placed at random (within the range where the camera sees all holes)
and a random hole of three, with the vision pipeline in the loop."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hrca.assembly.skill import Skill
from hrca.cell.twin.assembly import TwinRun, assemble_in_twin
from hrca.experiments.trials import run_trials
from hrca.jsonfile import write_json
from hrca.vision.pipeline import Detector

#: Seeds of the trials' scenes start here (the demonstration's scene is seed 0).
FIRST_TRIAL_SEED = 1000


def trial_record(run: TwinRun) -> dict[str, Any]:
    """One trial's row of results.json (errors in mm, None where not reached)."""

    def mm(value: float | None) -> float | None:
        return None if value is None else 1000.0 * value

    return {
        "seed": run.seed,
        "hole": run.outcome.hole,
        "success": run.outcome.success,
        "message": run.outcome.message,
        "localization_error_mm": mm(run.localization_error),
        "final_error_mm": mm(run.final_error),
        "approach_angle_deg": run.approach_angle_deg,
        "hold_displacement_mm": mm(run.outcome.hold_displacement),
        "bar_yaw_deg": run.bar_yaw_deg,
    }


def _trial(skill: Skill, detector: Detector, seed: int) -> dict[str, Any]:
    return trial_record(assemble_in_twin(skill, seed, detector))


def generalization_experiment(
    skill: Skill,
    trials: int,
    out_dir: Path,
    detector: str = "learned",
    progress: Callable[[int, dict[str, Any]], None] | None = None,
    workers: int = 1,
    joint_fit: bool = True,
    engine: str = "process",
    address: str | None = None,
) -> dict[str, Any]:
    """`trials` assemblies at random placements and holes (scene seeds FIRST_TRIAL_SEED on).

    Parameters
    ----------
    skill : Skill
        The skill learned from the demonstration.
    trials : int
        Number of trials.
    out_dir : pathlib.Path
        The folder DIR (made if missing).
    detector : str
        Which detector finds the holes (one of `hrca.vision.pipeline.DETECTORS`).
    progress : callable, optional
        Called with each trial's number and row when it is done.
    workers : int
        Processes to run the trials in.
    joint_fit : bool
        Whether the detector fits the holes jointly to the cell's bar (False: each on its
        own).
    engine : str
        Where the trials run: ``"process"``, ``"ray"`` or ``"dask"``
        (`hrca.experiments.executor`).
    address : str, optional
        The Ray or Dask cluster to join (None: a local one).

    Returns
    -------
    dict
        The results (the same for any engine and number of workers), also written to
        DIR/results.json, with DIR/report.md.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    seeds = range(FIRST_TRIAL_SEED, FIRST_TRIAL_SEED + trials)
    rows: list[dict[str, Any]] = []
    runs = run_trials(
        _trial, seeds, skill, detector, workers, joint_fit, engine=engine, address=address
    )
    for i, row in enumerate(runs):
        rows.append(row)
        if progress is not None:
            progress(i, row)
    successes = sum(row["success"] for row in rows)
    results = {
        "format": "hrca.experiment.generalization",
        "version": 1,
        "detector": detector,
        "joint_fit": joint_fit,
        "trials": trials,
        "successes": successes,
        "success_rate": successes / trials,
        "per_trial": rows,
    }
    write_json(out_dir / "results.json", results)
    (out_dir / "report.md").write_text(report(results), encoding="utf-8")
    return results


def _summary(values: list[float | None]) -> str:
    present = np.array([v for v in values if v is not None], dtype=float)
    if present.size == 0:
        return "—"
    return f"median {np.median(present):.3f}, max {present.max():.3f}"


def report(results: dict[str, Any]) -> str:
    """The Markdown report, beside the paper's 20/20."""
    rows = results["per_trial"]
    failures = [r for r in rows if not r["success"]]
    lines = [
        "# Generalisation: one demonstration, random bar placements and holes",
        "",
        f"{results['trials']} trials in the MuJoCo twin, the {results['detector']} detector in "
        "the loop (not ground truth), "
        + ("the holes fitted jointly to the bar" if results["joint_fit"] else "each hole alone")
        + "; the figures come from hrca's models.",
        "",
        f"- success: {results['successes']}/{results['trials']} "
        f"({100 * results['success_rate']:.1f} %; paper: 20/20)",
        f"- localisation error [mm]: {_summary([r['localization_error_mm'] for r in rows])}",
        f"- final tip error [mm]: {_summary([r['final_error_mm'] for r in rows])}",
        f"- final approach off the hole axis [deg]: "
        f"{_summary([r['approach_angle_deg'] for r in rows])}",
        f"- bolt moved while held [mm]: {_summary([r['hold_displacement_mm'] for r in rows])}",
        f"- bar yaw [deg]: {min(r['bar_yaw_deg'] for r in rows):.1f} to "
        f"{max(r['bar_yaw_deg'] for r in rows):.1f}",
    ]
    if failures:
        lines += ["", "Failures:", ""]
        lines += [f"- seed {r['seed']}, hole {r['hole']}: {r['message']}" for r in failures]
    return "\n".join(lines) + "\n"
