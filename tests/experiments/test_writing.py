"""Writing on the twin's whiteboard with z under force control."""

import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.experiments.writing import word_path, write_word, writing_measures


def test_the_letters_join_into_one_path():
    path = word_path("hrca", height=0.03)
    assert path.shape[1] == 2
    assert np.allclose(path[0], 0.0)
    assert path[:, 1].max() == pytest.approx(0.03)  # the h's ascender
    assert np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) > 0)


def test_a_letter_without_a_glyph_is_refused_with_the_ones_there_are():
    with pytest.raises(InvalidInputError, match="letters available: achlor"):
        word_path("hrcz")


@pytest.fixture(scope="module")
def written():
    return write_word("l", force=5.0)


def test_the_tip_presses_the_board_and_follows_the_letter(written):
    figures = writing_measures(written)
    assert figures["in_contact"] > 0.6
    assert 3.0 < figures["contact_force_n"]["mean"] < 7.0  # set to 5 N
    assert figures["trace_error_mm"]["median"] < 1.5
    # The tip never went through the board (the workspace stops it 10 mm under the face).
    assert written.tips[:, 2].min() > written.board_height - 0.005
