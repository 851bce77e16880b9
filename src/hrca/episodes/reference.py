"""Naming episodes on a command line: ``DATASET:SPEC``, SPEC one of ``N``, ``N,M,…``,
``A-B`` (inclusive), ``last`` or ``all``; e.g. ``out/demos:3``, ``out/demos:0-4,7``."""

from __future__ import annotations

from pathlib import Path

from hrca.episodes.dataset import INDEX, Episode, EpisodeDataset, EpisodeNotFoundError
from hrca.errors import InvalidInputError


def is_reference(text: str) -> bool:
    """Whether `text` names episodes (``DATASET:SPEC`` with an index in DATASET) rather than
    a file."""
    folder, colon, _ = text.rpartition(":")
    return bool(colon) and (Path(folder) / INDEX).exists()


def resolve(text: str) -> tuple[EpisodeDataset, list[Episode]]:
    """The dataset and the episodes `text` names, in the order named.

    Raises
    ------
    InvalidInputError
        If `text` is not ``DATASET:SPEC`` or SPEC is malformed.
    EpisodeNotFoundError
        If it names an episode the dataset does not hold (or none at all).
    FileNotFoundError, FileFormatError
        If DATASET has no readable index.
    """
    folder, colon, spec = text.rpartition(":")
    if not colon or not folder or not spec:
        raise InvalidInputError(
            f"episodes are named DATASET:N, DATASET:N,M, DATASET:A-B, DATASET:last or "
            f"DATASET:all, got {text!r}"
        )
    dataset = EpisodeDataset(folder)
    episodes = dataset.episodes()
    held = {e.index: e for e in episodes}
    if spec == "all":
        chosen = episodes
    elif spec == "last":
        chosen = [dataset.last()]
    else:
        chosen = [held[n] if n in held else _missing(dataset, n, held) for n in _numbers(spec)]
    if not chosen:
        raise EpisodeNotFoundError(f"{folder} holds no episode")
    return dataset, chosen


def _numbers(spec: str) -> list[int]:
    numbers: list[int] = []
    for part in spec.split(","):
        first, dash, last = part.partition("-")
        try:
            low = int(first)
            high = int(last) if dash else low
        except ValueError:
            raise InvalidInputError(
                f"episode numbers must be N, N,M or A-B (integers), got {spec!r}"
            ) from None
        if low < 0 or high < low:
            raise InvalidInputError(f"episode range {part!r} must be A-B with 0 ≤ A ≤ B")
        numbers.extend(range(low, high + 1))
    return numbers


def _missing(dataset: EpisodeDataset, number: int, held: dict[int, Episode]) -> Episode:
    raise EpisodeNotFoundError(
        f"{dataset.folder} holds no episode {number} (it holds {sorted(held)})"
    )
