"""Dynamic movement primitives learned from one demonstration.

`PositionDMP` (any dimension), `QuaternionDMP` (Ude et al. 2014) and `PoseDMP` (both on one
canonical system), with the rollouts they return and the shared `DMPSettings`.
"""

from hrca.dmp.pose import PoseDMP, PoseTrajectory
from hrca.dmp.position import PositionDMP, PositionTrajectory
from hrca.dmp.quaternion import OrientationTrajectory, QuaternionDMP
from hrca.dmp.settings import DMPSettings

__all__ = [
    "DMPSettings",
    "OrientationTrajectory",
    "PoseDMP",
    "PoseTrajectory",
    "PositionDMP",
    "PositionTrajectory",
    "QuaternionDMP",
]
