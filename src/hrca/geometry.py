"""Rigid-body geometry: unit quaternions (w, x, y, z) and the `Pose` of a frame.

Every function is vectorised: quaternions are arrays of shape (..., 4) in the order
(w, x, y, z), rotation vectors and points are (..., 3). A quaternion and its negative are the
same rotation; the functions here that compare, interpolate or take logarithms pick the
shortest rotation, so their results do not depend on the sign of the input. scipy speaks
(x, y, z, w): the conversion happens only inside `quat_to_matrix` / `quat_from_matrix`.

The quaternion logarithm follows Ude et al. (2014): for q = (cos θ, sin θ · u) with a unit
axis u, ``log q = θ u``, half the rotation angle times the axis, so ``2 log q`` is the
rotation vector and ``exp(log q) = q``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from hrca.errors import InvalidInputError
from hrca.validation import finite_array

_MIN_NORM = 1e-12
_IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


def quat_normalize(q: ArrayLike) -> NDArray:
    """Unit quaternions (..., 4) from any non-zero quaternions (..., 4).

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
    """Hamilton product a ∗ b of quaternions (..., 4), broadcast over leading axes."""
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
    """Conjugate q̄ (..., 4): the inverse rotation of a unit quaternion."""
    q = np.asarray(q, dtype=np.float64)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_canonical(q: ArrayLike) -> NDArray:
    """The sign of each quaternion (..., 4) with w ≥ 0 (the same rotation)."""
    q = np.asarray(q, dtype=np.float64)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_log(q: ArrayLike) -> NDArray:
    """Logarithm (..., 3) of unit quaternions (..., 4): half the rotation angle times the axis.

    Sign-aware: q and −q give the same result, the shortest rotation, with norm ≤ π/2.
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
    """Unit quaternions (..., 4) exp(v) of vectors v (..., 3): a rotation by 2‖v‖ about v."""
    v = np.asarray(v, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    # sin(angle) / angle, exact at 0.
    sinc = np.sinc(angle / np.pi)
    return np.concatenate((np.cos(angle), sinc * v), axis=-1)


def quat_angle(a: ArrayLike, b: ArrayLike) -> NDArray:
    """Angle (...,) [rad] in [0, π] of the rotation between unit quaternions a and b (..., 4).

    Sign-aware: angle(q, −q) = 0. Accurate for small angles (uses atan2, not arccos).
    """
    relative = quat_multiply(a, quat_conjugate(b))
    return 2.0 * np.arctan2(np.linalg.norm(relative[..., 1:], axis=-1), np.abs(relative[..., 0]))


def quat_slerp(a: ArrayLike, b: ArrayLike, t: ArrayLike) -> NDArray:
    """Spherical linear interpolation from a (t = 0) to b (t = 1) along the shortest rotation.

    a, b: unit quaternions (..., 4); t: fractions (...,), broadcast; returns (..., 4).
    """
    a = np.asarray(a, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)[..., None]
    step = quat_log(quat_multiply(quat_conjugate(a), b))
    return quat_multiply(a, quat_exp(t * step))


def quat_continuous(q: ArrayLike) -> NDArray:
    """A sequence of unit quaternions (T, 4) with signs chosen so neighbours agree (dot ≥ 0).

    The first sample keeps its sign. Real sensors hand out q and −q at random; a DMP needs the
    continuous sequence.
    """
    q = np.array(q, dtype=np.float64)
    if q.shape[0] < 2:
        return q
    flips = np.einsum("ij,ij->i", q[1:], q[:-1]) < 0.0
    sign = np.concatenate(([1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)))
    return q * sign[:, None]


def cross(a: NDArray, b: NDArray) -> NDArray:
    """Cross products (..., 3) of vectors (..., 3), broadcast (faster than np.cross on small
    arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=-1)


def quat_rotate(q: ArrayLike, v: ArrayLike) -> NDArray:
    """Vectors v (..., 3) rotated by unit quaternions q (..., 4)."""
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def quat_to_matrix(q: ArrayLike) -> NDArray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (w, x, y, z)."""
    q = np.asarray(q, dtype=np.float64)
    xyzw = np.roll(q.reshape(-1, 4), -1, axis=-1)
    return Rotation.from_quat(xyzw).as_matrix().reshape(*q.shape[:-1], 3, 3)


def quat_from_matrix(matrix: ArrayLike) -> NDArray:
    """Unit quaternions (..., 4) (w, x, y, z), w ≥ 0, of rotation matrices (..., 3, 3).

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


def _readonly(array: NDArray) -> NDArray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Pose:
    """The pose of a frame B in a frame A, ``T_a_b``: a position and an orientation.

    Parameters
    ----------
    position : array-like, shape (3,)
        Origin of B in A [m].
    quaternion : array-like, shape (4,)
        Orientation of B in A as a quaternion (w, x, y, z); normalised on construction.
    """

    position: NDArray = field(default_factory=lambda: np.zeros(3))
    quaternion: NDArray = field(default_factory=lambda: _IDENTITY_QUAT.copy())

    def __post_init__(self) -> None:
        position = finite_array("Pose.position", self.position, (3,)).copy()
        quaternion = quat_normalize(finite_array("Pose.quaternion", self.quaternion, (4,)))
        object.__setattr__(self, "position", _readonly(position))
        object.__setattr__(self, "quaternion", _readonly(quaternion))

    @classmethod
    def trusted(cls, position: NDArray, quaternion: NDArray) -> Pose:
        """A Pose from a finite position (3,) and a unit quaternion (4,) already checked by
        the caller (no validation: for hot loops inside hrca)."""
        pose = object.__new__(cls)
        object.__setattr__(pose, "position", _readonly(np.array(position, dtype=np.float64)))
        object.__setattr__(pose, "quaternion", _readonly(np.array(quaternion, dtype=np.float64)))
        return pose

    @classmethod
    def identity(cls) -> Pose:
        """The identity transform."""
        return cls()

    @classmethod
    def from_matrix(cls, matrix: ArrayLike) -> Pose:
        """Pose from a 4×4 homogeneous transform; the bottom row must be (0, 0, 0, 1)."""
        matrix = finite_array("transform", matrix, (4, 4))
        if not np.allclose(matrix[3], (0.0, 0.0, 0.0, 1.0), atol=1e-9):
            raise InvalidInputError(f"transform bottom row must be (0, 0, 0, 1), got {matrix[3]}")
        return cls(matrix[:3, 3], quat_from_matrix(matrix[:3, :3]))

    @classmethod
    def from_array(cls, array: ArrayLike) -> Pose:
        """Pose from (7,) [x, y, z, qw, qx, qy, qz] (m, unit quaternion)."""
        array = finite_array("pose array", array, (7,))
        return cls(array[:3], array[3:])

    def as_array(self) -> NDArray:
        """(7,) [x, y, z, qw, qx, qy, qz]."""
        return np.concatenate((self.position, self.quaternion))

    def as_matrix(self) -> NDArray:
        """4×4 homogeneous transform."""
        matrix = np.eye(4)
        matrix[:3, :3] = quat_to_matrix(self.quaternion)
        matrix[:3, 3] = self.position
        return matrix

    @property
    def rotation_matrix(self) -> NDArray:
        """3×3 rotation matrix of the orientation."""
        return quat_to_matrix(self.quaternion)

    def compose(self, other: Pose) -> Pose:
        """``T_a_c = T_a_b · T_b_c`` for self = T_a_b and other = T_b_c (also ``self @ other``)."""
        quaternion = quat_multiply(self.quaternion, other.quaternion)
        return Pose.trusted(
            self.position + quat_rotate(self.quaternion, other.position),
            quaternion / np.linalg.norm(quaternion),
        )

    __matmul__ = compose

    def inverse(self) -> Pose:
        """``T_b_a`` for self = T_a_b."""
        conjugate = quat_conjugate(self.quaternion)
        return Pose.trusted(-quat_rotate(conjugate, self.position), conjugate)

    def transform(self, points: ArrayLike) -> NDArray:
        """Points (..., 3) given in B, expressed in A [m]."""
        points = finite_array("points", points)
        return self.position + quat_rotate(self.quaternion, points)

    def to_dict(self) -> dict[str, list[float]]:
        """The JSON form hrca's files use: ``position`` [m] and ``quaternion_wxyz``."""
        return {
            "position": [float(v) for v in self.position],
            "quaternion_wxyz": [float(v) for v in self.quaternion],
        }

    @classmethod
    def from_dict(cls, document: dict) -> Pose:
        """Inverse of `to_dict`; raises KeyError or InvalidInputError on bad content."""
        return cls(document["position"], document["quaternion_wxyz"])

    def distance(self, other: Pose) -> tuple[float, float]:
        """(position distance [m], rotation angle [rad]) between two poses, sign-aware."""
        return (
            float(np.linalg.norm(self.position - other.position)),
            float(quat_angle(self.quaternion, other.quaternion)),
        )

    def __repr__(self) -> str:
        p = ", ".join(f"{x:.6g}" for x in self.position)
        q = ", ".join(f"{x:.6g}" for x in self.quaternion)
        return f"Pose(position=[{p}], quaternion=[{q}])"
