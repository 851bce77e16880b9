"""`Pose`: the pose of a frame B in a frame A (``T_a_b``), a position and a unit quaternion."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.errors import InvalidInputError
from hrca.geometry.quaternion import (
    quat_angle,
    quat_conjugate,
    quat_from_matrix,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
)
from hrca.validation import finite_array

_IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


def _readonly(array: NDArray) -> NDArray:
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Pose:
    """The pose of a frame B in a frame A, ``T_a_b``: a position and an orientation.

    Immutable: both arrays are read-only.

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
        """A Pose from values already checked by the caller (no validation: for hot loops
        inside hrca).

        Parameters
        ----------
        position : ndarray, shape (3,)
            Finite position [m]; copied.
        quaternion : ndarray, shape (4,)
            Unit quaternion (w, x, y, z); copied, not normalised.

        Returns
        -------
        Pose
        """
        pose = object.__new__(cls)
        object.__setattr__(pose, "position", _readonly(np.array(position, dtype=np.float64)))
        object.__setattr__(pose, "quaternion", _readonly(np.array(quaternion, dtype=np.float64)))
        return pose

    @classmethod
    def identity(cls) -> Pose:
        """The identity transform.

        Returns
        -------
        Pose
        """
        return cls()

    @classmethod
    def from_matrix(cls, matrix: ArrayLike) -> Pose:
        """Pose from a homogeneous transform.

        Parameters
        ----------
        matrix : array-like, shape (4, 4)
            Rotation in the upper left, position [m] in the last column, bottom row
            (0, 0, 0, 1).

        Returns
        -------
        Pose

        Raises
        ------
        InvalidInputError
            If the bottom row is not (0, 0, 0, 1) or the rotation part is not a rotation.
        """
        matrix = finite_array("transform", matrix, (4, 4))
        if not np.allclose(matrix[3], (0.0, 0.0, 0.0, 1.0), atol=1e-9):
            raise InvalidInputError(f"transform bottom row must be (0, 0, 0, 1), got {matrix[3]}")
        return cls(matrix[:3, 3], quat_from_matrix(matrix[:3, :3]))

    @classmethod
    def from_array(cls, array: ArrayLike) -> Pose:
        """Pose from [x, y, z, qw, qx, qy, qz].

        Parameters
        ----------
        array : array-like, shape (7,)
            Position [m] and quaternion (w, x, y, z; normalised on construction).

        Returns
        -------
        Pose
        """
        array = finite_array("pose array", array, (7,))
        return cls(array[:3], array[3:])

    def as_array(self) -> NDArray:
        """The pose as one array.

        Returns
        -------
        ndarray, shape (7,)
            [x, y, z, qw, qx, qy, qz] (m, unit quaternion).
        """
        return np.concatenate((self.position, self.quaternion))

    def as_matrix(self) -> NDArray:
        """The homogeneous transform.

        Returns
        -------
        ndarray, shape (4, 4)
        """
        matrix = np.eye(4)
        matrix[:3, :3] = quat_to_matrix(self.quaternion)
        matrix[:3, 3] = self.position
        return matrix

    @property
    def rotation_matrix(self) -> NDArray:
        """The rotation matrix (3, 3) of the orientation."""
        return quat_to_matrix(self.quaternion)

    def compose(self, other: Pose) -> Pose:
        """``T_a_c = T_a_b · T_b_c`` for self = T_a_b and other = T_b_c (also ``self @ other``).

        Parameters
        ----------
        other : Pose
            ``T_b_c``.

        Returns
        -------
        Pose
            ``T_a_c``, its quaternion renormalised.
        """
        quaternion = quat_multiply(self.quaternion, other.quaternion)
        return Pose.trusted(
            self.position + quat_rotate(self.quaternion, other.position),
            quaternion / np.linalg.norm(quaternion),
        )

    __matmul__ = compose

    def inverse(self) -> Pose:
        """``T_b_a`` for self = T_a_b.

        Returns
        -------
        Pose
        """
        conjugate = quat_conjugate(self.quaternion)
        return Pose.trusted(-quat_rotate(conjugate, self.position), conjugate)

    def transform(self, points: ArrayLike) -> NDArray:
        """Points given in B, expressed in A.

        Parameters
        ----------
        points : array-like, shape (..., 3)
            Points in B [m].

        Returns
        -------
        ndarray, shape (..., 3)
            The same points in A [m].
        """
        points = finite_array("points", points)
        return self.position + quat_rotate(self.quaternion, points)

    def to_dict(self) -> dict[str, list[float]]:
        """The JSON form hrca's files use.

        Returns
        -------
        dict
            ``position`` [m] (3 numbers) and ``quaternion_wxyz`` (4 numbers).
        """
        return {
            "position": [float(v) for v in self.position],
            "quaternion_wxyz": [float(v) for v in self.quaternion],
        }

    @classmethod
    def from_dict(cls, document: dict) -> Pose:
        """Inverse of `to_dict`.

        Parameters
        ----------
        document : dict
            With ``position`` and ``quaternion_wxyz``.

        Returns
        -------
        Pose

        Raises
        ------
        KeyError
            If a key is missing.
        InvalidInputError
            If a value has the wrong shape or is not finite.
        """
        return cls(document["position"], document["quaternion_wxyz"])

    def distance(self, other: Pose) -> tuple[float, float]:
        """How far apart two poses are, sign-aware in the orientation.

        Parameters
        ----------
        other : Pose

        Returns
        -------
        tuple of float
            (position distance [m], rotation angle [rad] in [0, π]).
        """
        return (
            float(np.linalg.norm(self.position - other.position)),
            float(quat_angle(self.quaternion, other.quaternion)),
        )

    def __repr__(self) -> str:
        p = ", ".join(f"{x:.6g}" for x in self.position)
        q = ", ".join(f"{x:.6g}" for x in self.quaternion)
        return f"Pose(position=[{p}], quaternion=[{q}])"
