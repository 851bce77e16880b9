"""Insertion when the hole is not where the camera says: a sweep of the camera's extrinsic
calibration error and of the holes' clearance, over held-out scenes, with and without the
force-guided search (`hrca.assembly.search`).

Each trial seed fixes the scene, the hole, the noise and the direction of the calibration
error (a translation of `mm` along one random direction and a rotation of `deg` about
another, `Stream.CALIBRATION`), so that every treatment and clearance meets the same errors.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hrca.assembly.correction import CalibrationLearner
from hrca.assembly.search import SearchSettings
from hrca.assembly.skill import Skill
from hrca.assembly.task import TaskSettings
from hrca.cell.twin.assembly import TwinRun, assemble_in_twin
from hrca.geometry import Pose, quat_exp
from hrca.jsonfile import write_json
from hrca.randomness import Stream, stream
from hrca.sim.scene import BarGeometry, PlacementRanges
from hrca.vision.pipeline import Detector

#: Calibration errors (translation [mm], rotation [deg]) swept.
ERRORS = ((0.0, 0.0), (1.0, 0.3), (2.0, 0.5), (3.0, 1.0))
#: Hole clearances swept (hole diameter less the bolt's) [mm].
CLEARANCES_MM = (0.1, 0.2, 0.5)
#: The treatments compared, by name: no search, and the search in its two modes.
TREATMENTS: dict[str, SearchSettings | None] = {
    "no search": None,
    "search, admittance": SearchSettings(mode="admittance"),
    "search, stiffness": SearchSettings(mode="stiffness"),
}
#: Held-out scene seeds start here (the demonstration is scene 0, other experiments 1000 on).
FIRST_SEED = 3000
#: Scene seeds of the learning sequences start here.
FIRST_LEARNING_SEED = 4000
#: The clearance the learning sequences run at [mm].
LEARNING_CLEARANCE_MM = 0.2


def calibration_error(seed: int, mm: float, deg: float) -> Pose:
    """The calibration error of trial `seed`: `mm` [mm] along a random direction, `deg` [deg]
    about a random axis, in the camera's optical frame."""
    rng = stream(seed, Stream.CALIBRATION)
    direction, axis = rng.normal(size=3), rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    axis /= np.linalg.norm(axis)
    return Pose(1e-3 * mm * direction, quat_exp(0.5 * np.radians(deg) * axis))


def miscalibrated_run(
    skill: Skill,
    detector: Detector,
    seed: int,
    mm: float,
    deg: float,
    clearance_mm: float,
    settings: TaskSettings,
    ranges: PlacementRanges | None = None,
) -> TwinRun:
    """One assembly of scene `seed` in the twin with the camera's extrinsics off by
    `calibration_error(seed, mm, deg)` and holes of `clearance_mm` [mm] clearance."""
    return assemble_in_twin(
        skill,
        seed,
        detector,
        settings=settings,
        ranges=ranges,
        bar=BarGeometry(clearance=1e-3 * clearance_mm),
        calibration_error=calibration_error(seed, mm, deg),
    )


def outcome_row(run: TwinRun) -> dict[str, Any]:
    """How a run ended, for a row of results: success (the task's word and the bolt in the
    true hole), the task's word, its message, the localisation error [mm] and the search."""
    search = run.outcome.search
    return {
        "success": run.outcome.success and run.in_true_hole,
        "reported_success": run.outcome.success,
        "message": run.outcome.message,
        "verified": run.outcome.verified,
        "localization_error_mm": None
        if run.localization_error is None
        else 1e3 * run.localization_error,
        "searched": search is not None,
        "search_found": None if search is None else search.found,
        "search_time_s": None if search is None else search.duration,
        "search_distance_mm": None if search is None or not search.found else 1e3 * search.distance,
    }


def _trial(skill: Skill, detector: Detector, item: tuple) -> dict[str, Any]:
    seed, (mm, deg), clearance, treatment = item
    settings = TaskSettings(search=TREATMENTS[treatment])
    run = miscalibrated_run(skill, detector, seed, mm, deg, clearance, settings)
    return {
        "seed": seed,
        "error_mm": mm,
        "error_deg": deg,
        "clearance_mm": clearance,
        "treatment": treatment,
    } | outcome_row(run)


def _learning(skill: Skill, detector: Detector, item: tuple) -> dict[str, Any]:
    """One sequence of runs with one camera error and one learner across them."""
    (mm, deg), runs, learn = item
    learner = CalibrationLearner() if learn else None
    error = calibration_error(FIRST_LEARNING_SEED, mm, deg)  # one camera for the sequence
    rows = []
    for seed in range(FIRST_LEARNING_SEED, FIRST_LEARNING_SEED + runs):
        run = assemble_in_twin(
            skill,
            seed,
            detector,
            settings=TaskSettings(search=SearchSettings()),
            bar=BarGeometry(clearance=1e-3 * LEARNING_CLEARANCE_MM),
            calibration_error=error,
            learner=learner,
        )
        search = run.outcome.search
        rows.append(
            {
                "seed": seed,
                "success": run.outcome.success and run.in_true_hole,
                "localization_error_mm": None
                if run.localization_error is None
                else 1e3 * run.localization_error,
                "search_time_s": None if search is None else search.duration,
            }
        )
    correction = None if learner is None else learner.correction()
    return {
        "error_mm": mm,
        "error_deg": deg,
        "learner": learn,
        "runs": rows,
        "correction_shift_mm": None if correction is None else 1e3 * correction.shift,
        "correction_deg": None if correction is None else float(np.degrees(correction.angle)),
        "observations": None if correction is None else correction.observations,
    }


def miscalibration_experiment(
    skill: Skill,
    trials: int,
    out_dir: Path,
    detector: str = "classical",
    workers: int = 1,
    errors: tuple[tuple[float, float], ...] = ERRORS,
    clearances: tuple[float, ...] = CLEARANCES_MM,
    treatments: tuple[str, ...] = tuple(TREATMENTS),
    progress: Callable[[int, int], None] | None = None,
    learning_runs: int = 20,
    engine: str = "process",
    address: str | None = None,
) -> dict[str, Any]:
    """`trials` seeds for every (error, clearance, treatment); writes DIR/results.json
    (format ``hrca.experiment.miscalibration``) and DIR/report.md.

    Parameters
    ----------
    skill : Skill
        The skill learned from the demonstration.
    trials : int
        Held-out seeds (FIRST_SEED on) per combination.
    out_dir : pathlib.Path
        The folder DIR.
    detector : str
        The detector in the loop.
    workers : int
        Processes to run the trials in.
    errors, clearances, treatments
        The sweep (defaults: `ERRORS`, `CLEARANCES_MM`, all of `TREATMENTS`).
    progress : callable, optional
        Called with (trials done, trials in all).
    learning_runs : int
        Runs of each learning sequence (0: none): for each error but none, the same camera
        over runs at different placements, with the search, with and without a
        `CalibrationLearner`.
    engine : str
        Where the trials run: ``"process"``, ``"ray"`` or ``"dask"``
        (`hrca.experiments.executor`).
    address : str, optional
        The Ray or Dask cluster to join (None: a local one).

    Returns
    -------
    dict
        The results.
    """
    from hrca.experiments.trials import run_trials

    out_dir.mkdir(parents=True, exist_ok=True)
    items = [
        (seed, error, clearance, treatment)
        for error in errors
        for clearance in clearances
        for treatment in treatments
        for seed in range(FIRST_SEED, FIRST_SEED + trials)
    ]
    where = {"engine": engine, "address": address}
    rows = list(run_trials(_trial, items, skill, detector, workers, progress=progress, **where))
    sequences = [
        (error, learning_runs, learn)
        for error in errors
        if learning_runs and any(error)
        for learn in (False, True)
    ]
    results = {
        "format": "hrca.experiment.miscalibration",
        "version": 1,
        "detector": detector,
        "trials": trials,
        "summary": summarize(rows),
        "per_trial": rows,
        "learning": list(run_trials(_learning, sequences, skill, detector, workers, **where)),
    }
    write_json(out_dir / "results.json", results)
    (out_dir / "report.md").write_text(report(results), encoding="utf-8")
    return results


def summarize(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (error, clearance, treatment): successes, trials, and the search's time where it
    found the hole (median, p95 [s])."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for row in rows:
        key = (row["error_mm"], row["error_deg"], row["clearance_mm"], row["treatment"])
        groups.setdefault(key, []).append(row)
    summary = []
    for (mm, deg, clearance, treatment), group in groups.items():
        times = [r["search_time_s"] for r in group if r["search_found"]]
        summary.append(
            {
                "error_mm": mm,
                "error_deg": deg,
                "clearance_mm": clearance,
                "treatment": treatment,
                "successes": sum(r["success"] for r in group),
                "trials": len(group),
                "searched": sum(r["searched"] for r in group),
                "search_time_median_s": float(np.median(times)) if times else None,
                "search_time_p95_s": float(np.percentile(times, 95)) if times else None,
            }
        )
    return summary


def report(results: dict[str, Any]) -> str:
    """The Markdown report: success per error and clearance, each treatment side by side."""
    summary = results["summary"]
    treatments = list(dict.fromkeys(row["treatment"] for row in summary))
    cells = {(r["error_mm"], r["error_deg"], r["clearance_mm"], r["treatment"]): r for r in summary}
    lines = [
        "# Insertion with a miscalibrated camera",
        "",
        f"{results['trials']} held-out scenes per cell (seeds {FIRST_SEED} on), the "
        f"{results['detector']} detector in the loop; the calibration error's direction drawn "
        "per seed, the same for every treatment and clearance. Success: the task reports the "
        "bolt inserted, held and released, and it is in the true hole. Search time: median / "
        "p95 [s] of the searches that found the hole.",
        "",
        "| error | clearance | " + " | ".join(treatments) + " | search time |",
        "|---|---:|" + "---:|" * len(treatments) + "---:|",
    ]
    for mm, deg, clearance in dict.fromkeys(k[:3] for k in cells):
        row = [cells[(mm, deg, clearance, t)] for t in treatments]
        rates = " | ".join(f"{r['successes']}/{r['trials']}" for r in row)
        times = [
            f"{r['search_time_median_s']:.1f} / {r['search_time_p95_s']:.1f}"
            for r in row
            if r["search_time_median_s"] is not None
        ]
        lines.append(
            f"| {mm:g} mm, {deg:g}° | {clearance:g} mm | {rates} | {'; '.join(times) or '—'} |"
        )
    if results.get("learning"):
        lines += [
            "",
            f"Learning over runs: one camera error per sequence, {LEARNING_CLEARANCE_MM:g} mm "
            f"clearance, placements from seed {FIRST_LEARNING_SEED} on, the search on; with and "
            "without the CalibrationLearner (localisation error after the correction; searches "
            "needed):",
            "",
            "| error | learner | success | localisation median [mm] (first run, rest) | "
            "searches | correction |",
            "|---|---|---:|---:|---:|---|",
        ]
        for sequence in results["learning"]:
            runs = sequence["runs"]
            errors = [r["localization_error_mm"] for r in runs if r["localization_error_mm"]]
            searches = sum(r["search_time_s"] is not None for r in runs)
            correction = (
                "—"
                if not sequence["learner"]
                else f"{sequence['correction_shift_mm']:.2f} mm, {sequence['correction_deg']:.2f}° "
                f"from {sequence['observations']} searches"
            )
            lines.append(
                f"| {sequence['error_mm']:g} mm, {sequence['error_deg']:g}° | "
                f"{'yes' if sequence['learner'] else 'no'} | "
                f"{sum(r['success'] for r in runs)}/{len(runs)} | "
                f"{errors[0]:.2f}, {np.median(errors[1:]):.2f} | {searches} | {correction} |"
            )
    return "\n".join(lines) + "\n"
