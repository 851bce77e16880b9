"""Boundary checks."""

import numpy as np
import pytest

from hrca.errors import HrcaError, InvalidInputError
from hrca.validation import (
    broadcast_batches,
    finite_array,
    float_in,
    increasing_times,
    positive_float,
    unit_quaternions,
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


def test_unit_quaternions_keep_round_off_normalise_drift_and_refuse_the_rest(caplog):
    exact = np.array([[0.5, 0.5, 0.5, 0.5], [1.0, 1e-9, 0.0, 0.0]])
    np.testing.assert_array_equal(unit_quaternions("q", exact), exact)  # kept as given
    assert caplog.text == ""
    with caplog.at_level("WARNING", logger="hrca.validation"):
        drifted = unit_quaternions("q", [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0005]])
    np.testing.assert_allclose(np.linalg.norm(drifted, axis=1), 1.0, rtol=0, atol=1e-15)
    assert "q: normalised 1 quaternion(s) whose norm was off 1 by up to 0.0005" in caplog.text
    with pytest.raises(InvalidInputError) as error:
        unit_quaternions("T.quaternion_wxyz", [2.0, 0.0, 0.0, 0.0])
    assert str(error.value) == (
        "T.quaternion_wxyz must be a unit quaternion (w, x, y, z), norm 1 ± 0.001; "
        "got [2.0, 0.0, 0.0, 0.0] with norm 2"
    )
    with pytest.raises(InvalidInputError, match=r"q\[1, 0\] must be a unit quaternion"):
        unit_quaternions("q", [[[1.0, 0.0, 0.0, 0.0]], [[0.0, 0.0, 0.0, 0.0]]])
    with pytest.raises(InvalidInputError, match=r"q must have shape \(\.\.\., 4\)"):
        unit_quaternions("q", [1.0, 0.0, 0.0])


def test_float_in_checks_the_interval_and_finiteness():
    assert float_in("d", 600, 0.0, 600.0, low_open=True) == 600.0
    assert float_in("s", 0, 0.0, 1.0) == 0.0
    for value in (0.0, -1.0, float("nan"), float("inf"), 600.5, True, "5"):
        with pytest.raises(InvalidInputError) as error:
            float_in("d", value, 0.0, 600.0, low_open=True)
        assert str(error.value) == f"d must be a finite number in (0, 600], got {value!r}"


def test_a_quaternion_too_large_to_square_is_refused_without_overflow():
    # Found by fuzz/demonstration.py: 1e200 in a file's quaternion overflowed the norm
    # (a RuntimeWarning) before it was refused.
    from hrca.validation import unit_quaternions

    with pytest.raises(InvalidInputError, match=r"q\[1\] must be a unit quaternion.*norm inf"):
        unit_quaternions("q", [[1.0, 0.0, 0.0, 0.0], [1e200, 0.0, 0.0, 0.0]])
