"""Named random streams: reproducible, independent of each other, keyed by name not order."""

import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.randomness import Stream, stream


def test_a_stream_is_reproducible_from_its_seed():
    a, b = stream(5, Stream.PERSON).random(8), stream(5, Stream.PERSON).random(8)
    assert a.tolist() == b.tolist()  # same path: exact


def test_streams_differ_between_components_and_seeds():
    draws = {(seed, c): stream(seed, c).random(4).tolist() for seed in (0, 1) for c in Stream}
    assert len({tuple(v) for v in draws.values()}) == len(draws)


def test_drawing_from_one_component_does_not_shift_another():
    sensor = stream(3, Stream.FT_NOISE)
    sensor.normal(size=1000)  # one component reads a lot more
    assert stream(3, Stream.CAMERA_NOISE).random(4).tolist() == (
        stream(3, Stream.CAMERA_NOISE).random(4).tolist()
    )


def test_the_scheme_is_the_documented_one():
    """SeedSequence(seed, spawn_key=(crc32(name),)): a reader can rebuild any stream."""
    import zlib

    expected = np.random.default_rng(
        np.random.SeedSequence(42, spawn_key=(zlib.crc32(b"hole_choice"),))
    )
    assert stream(42, Stream.HOLE_CHOICE).integers(0, 2**62, 4).tolist() == (
        expected.integers(0, 2**62, 4).tolist()
    )


@pytest.mark.parametrize("seed", [-3, 1.5, True, "1", None])
def test_a_bad_seed_is_refused(seed):
    with pytest.raises(InvalidInputError, match="a seed must be a non-negative integer"):
        stream(seed, Stream.SCENE)


def test_an_unknown_component_is_refused():
    with pytest.raises(InvalidInputError, match="component must be one of"):
        stream(0, "sensor")
