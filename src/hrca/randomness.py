"""Named random streams: one `numpy.random.Generator` per component, derived from a seed.

Every random choice in a simulated run comes from the stream of the component that makes it,
so one extra draw in one component (a sensor read more, a frame rendered more) never shifts
what another draws: the same scene seed gives the same bar, the same noise and the same hole
whatever else a run does, and the same person seed gives the same person in every
controller's trial.

A component's stream is `SeedSequence(entropy=seed, spawn_key=(crc32(name),))`, the way
numpy derives independent child streams, keyed by the component's name rather than by the
order children are spawned in; adding a component leaves the others' streams as they were.
"""

from __future__ import annotations

import numbers
import zlib
from enum import StrEnum

import numpy as np

from hrca.errors import InvalidInputError


class Stream(StrEnum):
    """The components that draw random numbers, by the seed they hang from."""

    #: Scene seed: the bar's placement, turn, slide, target hole and appearance.
    SCENE = "scene"
    #: Scene seed in an assembly, person seed in teaching: the F/T sensor's offsets, drift
    #: and noise.
    FT_NOISE = "ft_noise"
    #: Scene seed: the depth camera's noise and dropouts.
    CAMERA_NOISE = "camera_noise"
    #: Scene seed: which hole an assembly goes for when none is given.
    HOLE_CHOICE = "hole_choice"
    #: Person seed: the simulated person's reaction delay and tremor.
    PERSON = "person"
    #: Trial seed of the miscalibration experiment: the direction of the camera's
    #: calibration error.
    CALIBRATION = "calibration"
    #: Trial seed of the moving-bar experiment: how the worker carries the bar.
    CARRY = "carry"
    #: Scene seed: the simulated worker's timing when its hand does the task in view.
    WORKER = "worker"
    #: Seed of the DMP demo: its synthetic demonstration, and the new goals.
    DEMONSTRATION = "demonstration"
    GOALS = "goals"


def stream(seed: int, component: Stream) -> np.random.Generator:
    """The random stream of `component` for `seed` (a non-negative integer).

    Raises
    ------
    InvalidInputError
        If the seed is not a non-negative integer or the component is not a `Stream`.
    """
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InvalidInputError(f"a seed must be a non-negative integer, got {seed!r}")
    if not isinstance(component, Stream):
        raise InvalidInputError(
            f"component must be one of {[s.value for s in Stream]}, got {component!r}"
        )
    key = zlib.crc32(component.value.encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(key,)))
