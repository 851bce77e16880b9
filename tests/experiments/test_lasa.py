"""The position DMP on real human demonstrations (LASA handwriting)."""

import pytest

from hrca.errors import HrcaError
from hrca.experiments.lasa import lasa_demonstration, lasa_reproduction, lasa_shapes


def test_the_dataset_has_30_shapes_of_1000_samples():
    shapes = lasa_shapes()
    assert len(shapes) == 30
    times, positions = lasa_demonstration("Angle")
    assert times.shape == (1000,)
    assert positions.shape == (1000, 2)


@pytest.mark.parametrize("shape", ["Angle", "GShape", "Sine", "Snake", "heee"])
def test_reproduces_human_demonstrations_to_hundredths_of_a_millimetre(shape):
    result = lasa_reproduction(shape)
    # The shapes span 40–100 mm; the documented mean RMSE over all 30 is 0.01 mm.
    assert result.rmse_mm <= 0.05
    assert result.max_error_mm <= 0.5


def test_unknown_shape_lists_the_valid_ones():
    with pytest.raises(HrcaError, match="LASA has no shape 'Circle'; shapes are"):
        lasa_demonstration("Circle")
