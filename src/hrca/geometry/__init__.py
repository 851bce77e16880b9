"""Rigid-body geometry, the one SE(3)/SO(3) core of hrca: unit quaternions (w, x, y, z) and
the `Pose` of a frame.

- `hrca.geometry.quaternion`: the quaternion functions, vectorised with numpy;
- `hrca.geometry.pose`: `Pose`, the pose ``T_a_b`` of a frame B in a frame A;
- `hrca.geometry._kernels`: the same quaternion formulas as scalar numba kernels, for
  hrca's compiled integrators and controllers (not imported here, so importing
  `hrca.geometry` does not load numba).
"""

from hrca.geometry.pose import Pose
from hrca.geometry.quaternion import (
    cross,
    quat_angle,
    quat_canonical,
    quat_conjugate,
    quat_continuous,
    quat_exp,
    quat_from_matrix,
    quat_log,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_slerp,
    quat_to_matrix,
)

__all__ = [
    "Pose",
    "cross",
    "quat_angle",
    "quat_canonical",
    "quat_conjugate",
    "quat_continuous",
    "quat_exp",
    "quat_from_matrix",
    "quat_log",
    "quat_multiply",
    "quat_normalize",
    "quat_rotate",
    "quat_slerp",
    "quat_to_matrix",
]
