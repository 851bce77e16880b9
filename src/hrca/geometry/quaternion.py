"""Unit quaternions (w, x, y, z), vectorised with numpy.

Every function broadcasts over leading axes: quaternions are arrays of shape (..., 4) in the
order (w, x, y, z), rotation vectors and points are (..., 3). A quaternion and its negative
are the same rotation; the functions here that compare, interpolate or take logarithms pick
the shortest rotation, so their results do not depend on the sign of the input. scipy speaks
(x, y, z, w): the conversion happens only inside `quat_to_matrix` / `quat_from_matrix`.

The quaternion logarithm follows Ude et al. (2014): for q = (cos θ, sin θ · u) with a unit
axis u, ``log q = θ u``, half the rotation angle times the axis, so ``2 log q`` is the
rotation vector and ``exp(log q) = q``.

The compiled integrators and controllers use the scalar kernels of `hrca.geometry._kernels`
instead: the same formulas, one quaternion at a time, inside numba code.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from hrca.errors import InvalidInputError
from hrca.validation import finite_array

_MIN_NORM = 1e-12


def quat_normalize(q: ArrayLike) -> NDArray:
    """Unit quaternions from any non-zero quaternions.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Quaternions (w, x, y, z), any non-zero norm.

    Returns
    -------
    ndarray, shape (..., 4)
        ``q / ‖q‖``.

    Raises
    ------
    InvalidInputError
        If a quaternion has (close to) zero norm, or holds NaN or Inf.
    """
    q = finite_array("quaternion", q)
    if q.shape[-1:] != (4,):
        raise InvalidInputError(f"quaternion must have shape (..., 4), got {q.shape}")
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < _MIN_NORM):
        index = np.argwhere(norm[..., 0] < _MIN_NORM)[0]
        raise InvalidInputError(
            f"quaternion has zero norm at index {tuple(int(i) for i in index)}; "
            "a rotation needs a non-zero (w, x, y, z)"
        )
    return q / norm


def quat_multiply(a: ArrayLike, b: ArrayLike) -> NDArray:
    """Hamilton product a ∗ b (the rotation b, then a).

    Parameters
    ----------
    a, b : array-like, shape (..., 4)
        Quaternions (w, x, y, z), broadcast over the leading axes.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        (
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ),
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> NDArray:
    """Conjugate q̄ = (w, −x, −y, −z): the inverse rotation of a unit quaternion.

    Parameters
    ----------
    q : array-like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)
    """
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_canonical(q: ArrayLike) -> NDArray:
    """The sign of each quaternion with w ≥ 0 (the same rotation).

    Parameters
    ----------
    q : array-like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)
        q where w ≥ 0, −q where w < 0.
    """
    q = np.asarray(q, dtype=np.float64)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_log(q: ArrayLike) -> NDArray:
    """Logarithm of unit quaternions: half the rotation angle times the axis.

    Sign-aware: q and −q give the same result, the shortest rotation, with norm ≤ π/2.
    Below a vector-part norm of 1e-12 it uses the limit v / w of ``atan2(‖v‖, w) v / ‖v‖``
    (exact to rounding there, since ‖v‖² is below the resolution of w ≈ 1).

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z).

    Returns
    -------
    ndarray, shape (..., 3)
        ``log q`` [rad]; ``2 log q`` is the rotation vector.
    """
    q = quat_canonical(q)
    w = q[..., 0]
    v = q[..., 1:]
    norm_v = np.linalg.norm(v, axis=-1)
    half_angle = np.arctan2(norm_v, w)
    # half_angle / norm_v → 1 / w as norm_v → 0 (w ≈ 1 there since q is unit).
    small = norm_v < 1e-12
    scale = np.where(
        small, 1.0 / np.where(small, w, 1.0), half_angle / np.where(small, 1.0, norm_v)
    )
    return v * scale[..., None]


def quat_exp(v: ArrayLike) -> NDArray:
    """Exponential: the unit quaternion of a rotation by 2‖v‖ about v.

    Parameters
    ----------
    v : array-like, shape (..., 3)
        Half the rotation vector [rad].

    Returns
    -------
    ndarray, shape (..., 4)
        ``(cos ‖v‖, sin ‖v‖ · v / ‖v‖)``, exact at v = 0.
    """
    v = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    # sin(angle) / angle, exact at 0.
    sinc = np.sinc(angle / np.pi)
    return np.concatenate((np.cos(angle), sinc * v), axis=-1)


def quat_angle(a: ArrayLike, b: ArrayLike) -> NDArray:
    """Angle of the rotation between unit quaternions a and b.

    Sign-aware: angle(q, −q) = 0. Accurate for small angles (uses atan2, not arccos).

    Parameters
    ----------
    a, b : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z), broadcast.

    Returns
    -------
    ndarray, shape (...,)
        Angle [rad] in [0, π].
    """
    relative = quat_multiply(a, quat_conjugate(b))
    return 2.0 * np.arctan2(np.linalg.norm(relative[..., 1:], axis=-1), np.abs(relative[..., 0]))


def quat_slerp(a: ArrayLike, b: ArrayLike, t: ArrayLike) -> NDArray:
    """Spherical linear interpolation from a (t = 0) to b (t = 1) along the shortest rotation.

    Parameters
    ----------
    a, b : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z).
    t : array-like, shape (...,)
        Fractions, broadcast with the leading axes of a and b.

    Returns
    -------
    ndarray, shape (..., 4)
    """
    a = np.asarray(a, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    step = quat_log(quat_multiply(quat_conjugate(a), b))
    return quat_multiply(a, quat_exp(t * step))


def quat_continuous(q: ArrayLike) -> NDArray:
    """A sequence of unit quaternions with signs chosen so neighbours agree (dot ≥ 0).

    The first sample keeps its sign. Real sensors hand out q and −q at random; a DMP needs the
    continuous sequence.

    Parameters
    ----------
    q : array-like, shape (T, 4)
        Unit quaternions (w, x, y, z) in time order.

    Returns
    -------
    ndarray, shape (T, 4)
    """
    q = np.array(q, dtype=np.float64)
    if q.shape[0] < 2:
        return q
    flips = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0.0
    sign = np.concatenate(([1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)))
    return q * sign[:, None]


def cross(a: NDArray, b: NDArray) -> NDArray:
    """Cross products a × b, broadcast (faster than np.cross on small arrays).

    Parameters
    ----------
    a, b : ndarray, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def quat_rotate(q: ArrayLike, v: ArrayLike) -> NDArray:
    """Vectors rotated by unit quaternions: R(q) v.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z).
    v : array-like, shape (..., 3)
        Vectors, broadcast with q.

    Returns
    -------
    ndarray, shape (..., 3)
    """
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def quat_to_matrix(q: ArrayLike) -> NDArray:
    """Rotation matrices of unit quaternions.

    Parameters
    ----------
    q : array-like, shape (..., 4)
        Unit quaternions (w, x, y, z).

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    q = np.asarray(q, dtype=np.float64)
    xyzw = np.roll(q.reshape(-1, 4), -1, axis=-1)
    return Rotation.from_quat(xyzw).as_matrix().reshape(*q.shape[:-1], 3, 3)


def quat_from_matrix(matrix: ArrayLike) -> NDArray:
    """Unit quaternions (w ≥ 0) of rotation matrices.

    Parameters
    ----------
    matrix : array-like, shape (..., 3, 3)
        Rotation matrices.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions (w, x, y, z) with w ≥ 0.

    Raises
    ------
    InvalidInputError
        If a matrix is not a rotation (orthonormal with determinant +1, to 1e-6).
    """
    matrix = finite_array("rotation matrix", matrix)
    if matrix.shape[-2:] != (3, 3):
        raise InvalidInputError(f"rotation matrix must have shape (..., 3, 3), got {matrix.shape}")
    flat = matrix.reshape(-1, 3, 3)
    gram_error = np.abs(np.einsum("nji,njk->nik", flat, flat) - np.eye(3)).max(axis=(1, 2))
    if np.any(gram_error > 1e-6) or np.any(np.linalg.det(flat) < 0.0):
        raise InvalidInputError(
            "rotation matrix must be orthonormal with determinant +1 "
            f"(largest |RᵀR − I| = {gram_error.max():.2e})"
        )
    xyzw = Rotation.from_matrix(flat).as_quat()
    return quat_canonical(np.roll(xyzw, 1, axis=-1)).reshape(*matrix.shape[:-2], 4)
