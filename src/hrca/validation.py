"""Checks at the boundary of the numerics: they turn bad arrays into clear `InvalidInputError`s."""

from __future__ import annotations

import logging
import numbers
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.errors import InvalidInputError

log = logging.getLogger(__name__)

#: Largest |‖q‖ − 1| accepted of a quaternion from outside (a file, a caller). Within it the
#: quaternion is normalised; beyond it, it is no rotation but a mistake (a scale, a typo).
QUATERNION_NORM_TOLERANCE = 1e-3
#: |‖q‖ − 1| above which normalising is logged: more than float32 round-off.
_QUATERNION_DRIFT = 1e-6


def finite_array(name: str, value: ArrayLike, shape: Sequence[int | None] | None = None) -> NDArray:
    """Return `value` as a float64 array, checking its shape and that every entry is finite.

    Parameters
    ----------
    name : str
        Name of the argument, used in the error message.
    value : array_like
        The input.
    shape : sequence of int or None, optional
        Expected shape; `None` in a position accepts any length there.

    Raises
    ------
    InvalidInputError
        If the value is not numeric, has another shape, or holds NaN or Inf.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f"{name} must be numeric, got {type(value).__name__}") from error
    if shape is not None:
        expected = tuple(shape)
        if array.ndim != len(expected) or any(
            want is not None and got != want
            for got, want in zip(array.shape, expected, strict=True)
        ):
            names = ["N" if s is None else str(s) for s in expected]
            wanted = f"({names[0]},)" if len(names) == 1 else "(" + ", ".join(names) + ")"
            raise InvalidInputError(f"{name} must have shape {wanted}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise InvalidInputError(
            f"{name} holds NaN or Inf (first at index {tuple(int(i) for i in bad)})"
        )
    return array


def positive_float(name: str, value: float) -> float:
    """Return `value` as a float, checking that it is a finite real number > 0.

    Raises
    ------
    InvalidInputError
        If it is not (the message names `name`).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidInputError(f"{name} must be a finite number > 0, got {value!r}")
    number = float(value)
    if not np.isfinite(number) or number <= 0.0:
        raise InvalidInputError(f"{name} must be a finite number > 0, got {value!r}")
    return number


def positive_int(name: str, value: int) -> int:
    """Return `value`, checking that it is an integer > 0 (a bool is not).

    Raises
    ------
    InvalidInputError
        If it is not (the message names `name`).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value <= 0:
        raise InvalidInputError(f"{name} must be an integer > 0, got {value!r}")
    return int(value)


def float_in(name: str, value: float, low: float, high: float, low_open: bool = False) -> float:
    """Return `value` as a float, checking that it is a finite real number in [low, high].

    (low, high] where `low_open`.

    Raises
    ------
    InvalidInputError
        If it is not (the message names `name` and the interval).
    """
    interval = f"{'(' if low_open else '['}{low:g}, {high:g}]"
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InvalidInputError(f"{name} must be a finite number in {interval}, got {value!r}")
    number = float(value)
    if not (low < number if low_open else low <= number) or not number <= high:
        raise InvalidInputError(f"{name} must be a finite number in {interval}, got {value!r}")
    return number


def unit_quaternions(name: str, value: ArrayLike) -> NDArray:
    """Quaternions (..., 4) (w, x, y, z) from outside, of unit norm.

    A quaternion whose norm is 1 to round-off (1e-6) is returned as it is; one off by more is
    normalised with a logged warning; one off by more than `QUATERNION_NORM_TOLERANCE` is
    refused.

    Raises
    ------
    InvalidInputError
        If the values are not finite numbers of shape (..., 4), or a norm is off 1 by more
        than `QUATERNION_NORM_TOLERANCE` (the message names `name`, the index and the norm).
    """
    q = finite_array(name, value)
    if q.ndim == 0 or q.shape[-1] != 4:
        raise InvalidInputError(f"{name} must have shape (..., 4) (w, x, y, z), got {q.shape}")
    with np.errstate(over="ignore"):  # |q| beyond 1e154: the norm is inf, and refused below
        norm = np.linalg.norm(q, axis=-1)
    off = np.abs(norm - 1.0)
    if off.size and off.max() > QUATERNION_NORM_TOLERANCE:
        first = int(np.argmax(off.reshape(-1) > QUATERNION_NORM_TOLERANCE))
        index = tuple(int(i) for i in np.unravel_index(first, off.shape))
        where = f"[{', '.join(str(i) for i in index)}]" if index else ""
        raise InvalidInputError(
            f"{name}{where} must be a unit quaternion (w, x, y, z), norm 1 ± "
            f"{QUATERNION_NORM_TOLERANCE:g}; got {q[index].tolist()} with norm {norm[index]:.6g}"
        )
    drifted = int(np.count_nonzero(off > _QUATERNION_DRIFT))
    if not drifted:
        return q
    log.warning(
        "%s: normalised %d quaternion(s) whose norm was off 1 by up to %.2g",
        name,
        drifted,
        float(off.max()),
    )
    return q / np.where(off > _QUATERNION_DRIFT, norm, 1.0)[..., None]


def increasing_times(name: str, value: ArrayLike, min_samples: int = 2) -> NDArray:
    """Return time stamps (T,) [s] as float64, checking they are finite and increasing.

    Raises
    ------
    InvalidInputError
        If they are not finite, not strictly increasing, or fewer than `min_samples`.
    """
    times = finite_array(name, value, (None,))
    if times.size < min_samples:
        raise InvalidInputError(f"{name} needs at least {min_samples} samples, got {times.size}")
    steps = np.diff(times)
    if np.any(steps <= 0.0):
        i = int(np.argmax(steps <= 0.0))
        raise InvalidInputError(
            f"{name} must be strictly increasing, but {name}[{i + 1}] = {float(times[i + 1])} "
            f"follows {name}[{i}] = {float(times[i])}"
        )
    return times


def vector_batch(name: str, values: ArrayLike | None, width: int, default: NDArray) -> NDArray:
    """Vectors (B, width) from None (→ `default` (width,)), one vector (width,) or (B, width).

    Raises
    ------
    InvalidInputError
        If `values` has another shape, no rows, or holds NaN or Inf.
    """
    if values is None:
        return default[None, :].copy()
    array = finite_array(name, values)
    if array.ndim == 0 and width == 1:
        array = array.reshape(1)
    if array.ndim == 1:
        array = array[None, :]
    if array.ndim != 2 or array.shape[1] != width or array.shape[0] == 0:
        raise InvalidInputError(
            f"{name} must have shape ({width},) or (B, {width}), got {array.shape}"
        )
    return array


def broadcast_batches(**batches: NDArray) -> list[NDArray]:
    """Arrays (B_i, w_i) broadcast to one batch size B (each B_i is 1 or B).

    Raises
    ------
    InvalidInputError
        If two batch sizes other than 1 differ.
    """
    sizes = {array.shape[0] for array in batches.values()} - {1}
    if len(sizes) > 1:
        given = ", ".join(f"{name}: {array.shape[0]}" for name, array in batches.items())
        raise InvalidInputError(f"batch sizes differ ({given}); give equal sizes or one of 1")
    size = sizes.pop() if sizes else 1
    return [np.broadcast_to(array, (size, array.shape[1])).copy() for array in batches.values()]
