"""Running an experiment's twin trials, in this process or in worker processes: each worker
gets the skill and a detector of its own once, then takes trials one by one. The results come
back in the order of the trials, the same for any number of workers."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

from hrca.assembly.skill import Skill
from hrca.vision.pipeline import Detector, make_detector

#: A trial: (skill, detector, item) → its row of results.
Trial = Callable[[Skill, Detector, Any], dict[str, Any]]

_worker: dict[str, Any] = {}


def _start_worker(skill_document: dict[str, Any], detector: str, joint_fit: bool) -> None:
    """Per worker process: the skill and a detector of its own, one torch thread."""
    import torch

    torch.set_num_threads(1)
    _worker["skill"] = Skill.from_dict(skill_document)
    _worker["detector"] = make_detector(detector, joint_fit)


def _run(trial: Trial, item: Any) -> dict[str, Any]:
    return trial(_worker["skill"], _worker["detector"], item)


def run_trials(
    trial: Trial,
    items: Iterable[Any],
    skill: Skill,
    detector: str,
    workers: int = 1,
    joint_fit: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Iterator[dict[str, Any]]:
    """The rows of `trial` for each of `items`, in their order.

    Parameters
    ----------
    trial : callable
        (skill, detector, item) → row; a module-level function (worker processes import it).
    items : iterable
        What each trial runs on (picklable).
    skill : Skill
        The skill every trial uses.
    detector : str
        The detector every trial uses (one of `hrca.vision.pipeline.DETECTORS`).
    workers : int
        Processes to run the trials in (1: this one).
    joint_fit : bool
        Whether the detector fits the holes jointly to the cell's bar (see
        `hrca.vision.pipeline.make_detector`).
    progress : callable, optional
        Called with (trials done, trials in all) after each.

    Yields
    ------
    dict
        Each trial's row, as it comes.
    """
    items = list(items)
    for done, row in enumerate(_rows(trial, items, skill, detector, workers, joint_fit), 1):
        if progress is not None:
            progress(done, len(items))
        yield row


def _rows(
    trial: Trial, items: list[Any], skill: Skill, detector: str, workers: int, joint_fit: bool
) -> Iterator[dict[str, Any]]:
    if workers <= 1:
        find_holes = make_detector(detector, joint_fit)
        for item in items:
            yield trial(skill, find_holes, item)
        return
    import functools
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(
        workers,
        multiprocessing.get_context("spawn"),
        initializer=_start_worker,
        initargs=(skill.to_dict(), detector, joint_fit),
    ) as pool:
        yield from pool.map(functools.partial(_run, trial), items)
