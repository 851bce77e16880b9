"""Steps the cell sees for itself, in the twin: whole assemblies with the pedal replaced by the
scene signal (`hrca.cell.scene_steps`) and the simulated worker's hand in the camera's view,
its timing drawn at random; each inferred step boundary scored against the moment the
worker knows.

The two boundaries: "bar_placed" (the task leaves WAIT_FOR_BAR) and "parts_added" (it leaves
HOLD). The true moment of each is when the worker is done (the bar set, the nut tightened, no
more second looks) and its hand, along its path, has left the insertion zone (the
signal's zone: `SceneStepSettings.zone_low` / `zone_high`). An inferred boundary is a hit
when it comes within `WINDOW` after the true moment; one before it is a false trigger
(early), one after the window is late (a false trigger and a miss); none at all (the task
timed out) is a miss. Above all, the robot must never start (leave WAIT_FOR_BAR or HOLD)
while the hand is in the zone: the hand's clearance from the zone is taken at that moment.
The signal also guards the robot's movements (`hrca.assembly.zone_guard`); the worker never
reaches in while the robot moves, so a stop for a hand here is a false alarm (the robot's
own tool or the bolt taken for a hand), counted as `stopped_for_hand`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hrca.assembly.skill import Skill
from hrca.assembly.task import HAND_IN_ZONE, TaskSettings
from hrca.cell.assembly import AssemblySession
from hrca.cell.events import Event, EventBus, StepChanged
from hrca.cell.scene_steps import SceneStepSettings, SceneStepSignal
from hrca.cell.twin.devices import twin_devices
from hrca.experiments.generalization import FIRST_TRIAL_SEED
from hrca.experiments.trials import run_trials
from hrca.jsonfile import write_json
from hrca.randomness import Stream, stream
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.depth_noise import D435_NOISE
from hrca.sim.hand_body import HandGeometry, SimHand, first_clear
from hrca.sim.pedal import SimStepSignal
from hrca.sim.scene import sample_scene
from hrca.sim.worker import SimulatedWorker
from hrca.vision.pipeline import Detector

#: An inferred boundary within this time after the true moment is a hit [s].
WINDOW = 1.5
#: The longest wait in WAIT_FOR_BAR and HOLD before the task gives up [s].
STEP_TIMEOUT = 20.0
#: The boundaries: name, the step the task waits in, the step it goes on to.
BOUNDARIES = (("bar_placed", "wait_for_bar", "localize"), ("parts_added", "hold", "release"))


class _Watch:
    """The session's steps as they come, with the hand's clearance from the zone then."""

    def __init__(self, hand: SimHand, settings: SceneStepSettings) -> None:
        self.hand, self.settings = hand, settings
        self.steps: list[tuple[str, float, float]] = []  # step, time [s], clearance [m]

    def __call__(self, event: Event) -> None:
        if isinstance(event, StepChanged) and event.session == "assembly":
            clearance = self.hand.clearance(self.settings.zone_low, self.settings.zone_high)
            self.steps.append((event.step, event.time, clearance))


def run_with_scene_steps(
    skill: Skill,
    seed: int,
    detector: Detector,
    settings: SceneStepSettings | None = None,
) -> dict[str, Any]:
    """One assembly in the twin at the placement of `seed`, the steps seen by the scene signal.

    The worker's hand carries the bar in and adds the parts in view, its timing from the
    worker's stream of `seed`; the pedal is there but nobody presses it. The camera's depth
    carries the D435 noise model (`hrca.sim.depth_noise.D435_NOISE`, which the twin's
    devices leave out), and it renders no segmentation (nothing here uses it).

    Parameters
    ----------
    skill : Skill
        The insertion skill.
    seed : int
        The scene's seed (placement, noise, hole choice and the worker's timing).
    detector : Detector
        Localises the holes for the task (the signal uses the classical detector).
    settings : SceneStepSettings, optional
        The scene signal's settings.

    Returns
    -------
    dict
        The run's row of results.json (docs/file-formats.md).
    """
    settings = settings or SceneStepSettings()
    cell = SimCell(sample_scene(seed), hand=HandGeometry())
    devices = twin_devices(cell, seed)
    camera, pedal = devices.camera, devices.pedal
    assert isinstance(camera, SimRGBDCamera)
    assert isinstance(pedal, SimStepSignal)
    camera.noise, camera.segmentation = D435_NOISE, False
    hand = SimHand(cell)
    worker = SimulatedWorker(cell, pedal, hand=hand, rng=stream(seed, Stream.WORKER))
    watch = _Watch(hand, settings)
    bus = EventBus()
    bus.subscribe(watch)
    bus.subscribe(lambda e: worker.on_step(e.step) if isinstance(e, StepChanged) else None)
    task = TaskSettings(pedal_timeout=STEP_TIMEOUT)
    with devices:
        session = AssemblySession(devices, detector, skill, task, bus, scene_steps=settings)
        outcome = session.run(None, stream(seed, Stream.HOLE_CHOICE))
    signal = session.signal
    assert isinstance(signal, SceneStepSignal)
    entered = {step: time for step, time, _ in watch.steps}
    boundaries = {}
    for name, waits_in, goes_on in BOUNDARIES:
        if waits_in not in entered:
            continue
        done = worker.finished.get(waits_in)
        assert worker.path is not None
        truth = None
        if done is not None:
            truth = first_clear(hand, worker.path, done, settings.zone_low, settings.zone_high)
        left = next(((t, c) for step, t, c in watch.steps if step == goes_on), None)
        boundaries[name] = _score(truth, left, worker.behaviour.get(waits_in, []))
    return {
        "seed": seed,
        "hole": outcome.hole,
        "success": outcome.success,
        "message": outcome.message,
        "frames": signal.frames,
        "stopped_for_hand": outcome.message.endswith(HAND_IN_ZONE),
        "boundaries": boundaries,
    }


def _score(
    truth: float | None, left: tuple[float, float] | None, behaviour: list[str]
) -> dict[str, Any]:
    """One boundary of one run: the true moment, the inferred one, how it scores."""
    detected, clearance = left if left is not None else (None, None)
    if detected is None:
        outcome = "missed"
    elif truth is None or detected < truth:
        outcome = "early"
    elif detected > truth + WINDOW:
        outcome = "late"
    else:
        outcome = "hit"
    return {
        "truth_s": truth,
        "detected_s": detected,
        "delay_s": None if detected is None or truth is None else detected - truth,
        "outcome": outcome,
        "hand_clearance_mm": None if clearance is None else 1000.0 * clearance,
        "hand_in_zone": None if clearance is None else bool(clearance <= 0.0),
        "behaviour": behaviour,
    }


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Precision, recall, delays and false triggers of each boundary over the runs.

    Parameters
    ----------
    rows : list of dict
        The runs' rows (`run_with_scene_steps`).

    Returns
    -------
    dict
        By boundary name: counts (`true`, `detected`, `hits`, `early`, `late`, `missed`),
        `precision`, `recall` (null where undefined), `delay_s` (`median`, `p95`, `max` over
        the hits), `started_with_hand_in_zone` and `min_hand_clearance_mm` (at the moment
        the robot started), and `by_behaviour` (hits and runs by what the hand did after the
        work).
    """
    summary = {}
    for name, _, _ in BOUNDARIES:
        marks = [row["boundaries"][name] for row in rows if name in row["boundaries"]]
        count = {k: sum(m["outcome"] == k for m in marks) for k in ("hit", "early", "late")}
        true = sum(m["truth_s"] is not None for m in marks)
        detected = sum(m["detected_s"] is not None for m in marks)
        delays = np.array([m["delay_s"] for m in marks if m["outcome"] == "hit"])
        clearances = [m["hand_clearance_mm"] for m in marks if m["hand_clearance_mm"] is not None]
        habits: dict[str, dict[str, int]] = {}
        for m in marks:
            key = " + ".join(m["behaviour"]) or "straight out"
            habit = habits.setdefault(key, {"runs": 0, "hits": 0})
            habit["runs"] += 1
            habit["hits"] += m["outcome"] == "hit"
        summary[name] = {
            "true": true,
            "detected": detected,
            "hits": count["hit"],
            "early": count["early"],
            "late": count["late"],
            "missed": sum(m["outcome"] == "missed" for m in marks),
            "precision": count["hit"] / detected if detected else None,
            "recall": count["hit"] / true if true else None,
            "delay_s": None
            if delays.size == 0
            else {
                "median": float(np.median(delays)),
                "p95": float(np.percentile(delays, 95)),
                "max": float(delays.max()),
            },
            "started_with_hand_in_zone": sum(bool(m["hand_in_zone"]) for m in marks),
            "min_hand_clearance_mm": min(clearances) if clearances else None,
            "by_behaviour": habits,
        }
    return summary


def _trial(skill: Skill, detector: Detector, item: tuple) -> dict[str, Any]:
    seed, settings = item
    return run_with_scene_steps(skill, seed, detector, settings)


def steps_experiment(
    skill: Skill,
    runs: int,
    out_dir: Path,
    detector: str = "classical",
    progress: Callable[[int, dict[str, Any]], None] | None = None,
    settings: SceneStepSettings | None = None,
    workers: int = 1,
    engine: str = "process",
    address: str | None = None,
) -> dict[str, Any]:
    """`runs` assemblies (scene seeds FIRST_TRIAL_SEED on) with the steps seen by the scene.

    Parameters
    ----------
    skill : Skill
        The insertion skill.
    runs : int
        Number of assemblies.
    out_dir : pathlib.Path
        The folder DIR (made if missing).
    detector : str
        Which detector localises the holes for the task (`hrca.vision.pipeline.DETECTORS`).
    progress : callable, optional
        Called with each run's number and row when it is done.
    settings : SceneStepSettings, optional
        The scene signal's settings.
    workers : int
        Workers to run the assemblies in.
    engine : str
        Where they run: ``"process"``, ``"ray"`` or ``"dask"`` (`hrca.experiments.executor`).
    address : str, optional
        The Ray or Dask cluster to join (None: a local one).

    Returns
    -------
    dict
        The results, also written to DIR/results.json (format ``hrca.experiment.steps``),
        with DIR/report.md; both are written again after every run (`runs` says how many
        are done, in seed order), so that a long experiment stopped early keeps what it did.
    """
    settings = settings or SceneStepSettings()
    out_dir.mkdir(parents=True, exist_ok=True)
    items = [(seed, settings) for seed in range(FIRST_TRIAL_SEED, FIRST_TRIAL_SEED + runs)]
    rows: list[dict[str, Any]] = []
    results: dict[str, Any] = {}
    for i, row in enumerate(
        run_trials(_trial, items, skill, detector, workers, engine=engine, address=address)
    ):
        rows.append(row)
        results = _results(rows, detector, settings)
        write_json(out_dir / "results.json", results)
        (out_dir / "report.md").write_text(report(results), encoding="utf-8")
        if progress is not None:
            progress(i, rows[-1])
    return results


def _results(
    rows: list[dict[str, Any]], detector: str, settings: SceneStepSettings
) -> dict[str, Any]:
    """The results of the runs done so far (docs/file-formats.md)."""
    return {
        "format": "hrca.experiment.steps",
        "version": 1,
        "detector": detector,
        "runs": len(rows),
        "successes": sum(row["success"] for row in rows),
        "stopped_for_hand": sum(row["stopped_for_hand"] for row in rows),
        "window_s": WINDOW,
        "step_timeout_s": STEP_TIMEOUT,
        "settings": _settings_record(settings),
        "boundaries": summarize(rows),
        "per_run": rows,
    }


def _settings_record(settings: SceneStepSettings) -> dict[str, Any]:
    """The signal's settings as JSON (tuples as lists)."""
    return {
        name: [list(v) for v in value] if name == "tool_envelope" else value
        for name, value in vars(settings).items()
    }


def report(results: dict[str, Any]) -> str:
    """The Markdown report: per boundary, precision, recall, delays and false triggers."""
    lines = [
        "# Steps seen by the cell: no pedal",
        "",
        f"{results['runs']} assemblies in the MuJoCo twin, the steps inferred from the camera "
        f"and the F/T sensor, the worker's hand in view with random timing; "
        f"{results['successes']}/{results['runs']} assembled, "
        f"{results['stopped_for_hand']} stopped for a hand while the robot moved. "
        f"A boundary is a hit within "
        f"{results['window_s']:g} s after the true moment (the worker done and its hand out "
        "of the insertion zone), not before it.",
        "",
        "| boundary | true | detected | hits | early | late | missed | precision | recall "
        "| delay median / p95 / max [s] | started with the hand in the zone | min clearance "
        "[mm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]

    def share(value: float | None) -> str:
        return "—" if value is None else f"{100 * value:.1f} %"

    for name, s in results["boundaries"].items():
        delay = s["delay_s"]
        delays = "—" if delay is None else f"{delay['median']:.2f} / {delay['p95']:.2f} / "
        delays += "" if delay is None else f"{delay['max']:.2f}"
        clearance = s["min_hand_clearance_mm"]
        lines.append(
            f"| {name} | {s['true']} | {s['detected']} | {s['hits']} | {s['early']} | "
            f"{s['late']} | {s['missed']} | {share(s['precision'])} | {share(s['recall'])} | "
            f"{delays} | {s['started_with_hand_in_zone']} | "
            f"{'—' if clearance is None else f'{clearance:.0f}'} |"
        )
    lines += ["", "By what the hand did after the work (hits / runs):", ""]
    for name, s in results["boundaries"].items():
        habits = ", ".join(f"{k} {v['hits']}/{v['runs']}" for k, v in s["by_behaviour"].items())
        lines.append(f"- {name}: {habits}")
    failures = [r for r in results["per_run"] if not r["success"]]
    if failures:
        lines += ["", "Assemblies that failed:", ""]
        lines += [f"- seed {r['seed']}: {r['message']}" for r in failures]
    return "\n".join(lines) + "\n"
