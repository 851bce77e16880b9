"""Running an experiment's twin trials on an engine (`hrca.experiments.executor`: this process,
local processes, Ray, Dask): each worker gets the skill and a detector of its own once, then
takes trials one by one. The results come back in the order of the trials, the same for any
engine and number of workers (each trial draws from its own scene seed's streams)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from hrca.assembly.skill import Skill
from hrca.experiments.executor import make_executor
from hrca.vision.pipeline import Detector, make_detector

#: A trial: (skill, detector, item) → its row of results.
Trial = Callable[[Skill, Detector, Any], dict[str, Any]]

#: Per worker: the skill, the default detector's name and joint fit, and the detectors made.
_worker: dict[str, Any] = {}


def _start_worker(
    skill_document: dict[str, Any], detector: str, joint_fit: bool, one_thread: bool
) -> None:
    """Per worker: the skill and the detector of its own; one torch thread where several
    workers share the machine's cores."""
    if one_thread:
        import torch

        torch.set_num_threads(1)
    _worker.clear()
    _worker.update(
        skill=Skill.from_dict(skill_document), detector=detector, joint_fit=joint_fit, made={}
    )


def worker_detector(name: str | None = None) -> Detector:
    """In a trial: this worker's detector `name` (None: the one the trials were started with),
    made on first use and kept (its model loaded once per worker)."""
    name = name or _worker["detector"]
    made = _worker["made"]
    if name not in made:
        made[name] = make_detector(name, _worker["joint_fit"])
    return made[name]


def _run(trial: Trial, item: Any) -> dict[str, Any]:
    return trial(_worker["skill"], worker_detector(), item)


def run_trials(
    trial: Trial,
    items: Iterable[Any],
    skill: Skill,
    detector: str,
    workers: int = 1,
    joint_fit: bool = True,
    progress: Callable[[int, int], None] | None = None,
    engine: str = "process",
    address: str | None = None,
) -> Iterator[dict[str, Any]]:
    """The rows of `trial` for each of `items`, in their order.

    Parameters
    ----------
    trial : callable
        (skill, detector, item) → row; a module-level function (workers import it).
    items : iterable
        What each trial runs on (picklable).
    skill : Skill
        The skill every trial uses (sent to the workers as its dict).
    detector : str
        The detector every trial uses (one of `hrca.vision.pipeline.DETECTORS`).
    workers : int
        Workers to run the trials in (process engine, 1: this process).
    joint_fit : bool
        Whether the detector fits the holes jointly to the cell's bar (see
        `hrca.vision.pipeline.make_detector`).
    progress : callable, optional
        Called with (trials done, trials in all) after each.
    engine : str
        ``"process"``, ``"ray"`` or ``"dask"`` (`hrca.experiments.executor.make_executor`).
    address : str, optional
        The Ray or Dask cluster to join (None: a local one).

    Yields
    ------
    dict
        Each trial's row, as it comes.
    """
    items = list(items)
    if not items:
        return
    shared = engine != "process" or workers > 1
    with make_executor(
        engine,
        workers,
        address,
        _start_worker,
        (skill.to_dict(), detector, joint_fit, shared),
    ) as executor:
        rows = executor.map(functools.partial(_run, trial), items)
        for done, row in enumerate(rows, 1):
            if progress is not None:
                progress(done, len(items))
            yield row
