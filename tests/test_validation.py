"""Boundary checks."""

import numpy as np
import pytest

from hrca.errors import HrcaError, InvalidInputError
from hrca.validation import (
    broadcast_batches,
    finite_array,
    increasing_times,
    positive_float,
    vector_batch,
)


def test_errors_belong_to_one_family_and_are_value_errors():
    assert issubclass(InvalidInputError, HrcaError)
    assert issubclass(InvalidInputError, ValueError)


def test_finite_array_checks_shape_and_values():
    assert finite_array("x", [[1, 2, 3]], (None, 3)).dtype == np.float64
    with pytest.raises(InvalidInputError, match=r"x must have shape \(N, 3\), got \(1, 2\)"):
        finite_array("x", [[1, 2]], (None, 3))
    with pytest.raises(InvalidInputError, match=r"first at index \(1, 0\)"):
        finite_array("x", [[1.0], [np.inf]])
    with pytest.raises(InvalidInputError, match="x must be numeric, got str"):
        finite_array("x", "abc")


def test_positive_float_and_times():
    assert positive_float("dt", 2) == 2.0
    for bad in (0, -1, float("nan"), float("inf")):
        with pytest.raises(InvalidInputError, match="dt must be a finite number > 0"):
            positive_float("dt", bad)
    with pytest.raises(InvalidInputError, match=r"t\[2\] = 1.0 follows t\[1\] = 1.0"):
        increasing_times("t", [0.0, 1.0, 1.0])
    with pytest.raises(InvalidInputError, match="at least 3 samples, got 2"):
        increasing_times("t", [0.0, 1.0], min_samples=3)


def test_vector_batches_broadcast():
    default = np.zeros(3)
    assert vector_batch("v", None, 3, default).shape == (1, 3)
    assert vector_batch("v", [1, 2, 3], 3, default).shape == (1, 3)
    a, b = broadcast_batches(a=np.zeros((1, 3)), b=np.ones((4, 2)))
    assert a.shape == (4, 3)
    assert b.shape == (4, 2)
    with pytest.raises(InvalidInputError, match="batch sizes differ"):
        broadcast_batches(a=np.zeros((2, 3)), b=np.ones((4, 2)))


def test_positive_float_refuses_other_types():
    for bad in ("abc", [2.0], True, None):
        with pytest.raises(InvalidInputError, match="must be a finite number > 0"):
            positive_float("duration", bad)
    assert positive_float("duration", np.float32(2.5)) == 2.5
