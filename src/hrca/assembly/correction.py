"""What contact teaches about the camera: where the bolt found each hole against where the
camera saw it, kept over runs, and turned into a correction of the holes the camera sees next
(an online correction of its extrinsic calibration, reported, with a reset).

With observations from at least three places that span the table the correction is a rigid
motion (rotation and translation, Kabsch on the seen and found hole centres), which is what a
calibration that is off does to the points it measures; with fewer it is the mean offset. A
fit that would turn by more than `max_angle` or move by more than `max_shift` is refused: that
is no calibration error but a wrong observation.

All positions in the robot base frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hrca.geometry import Pose, quat_angle
from hrca.jsonfile import JsonDocument
from hrca.validation import finite_array, positive_float


@dataclass(frozen=True)
class Correction:
    """The correction now, T_corrected = `transform` · T_seen.

    Parameters
    ----------
    transform : Pose
        The rigid motion applied to what the camera sees (base frame).
    observations : int
        How many found holes it rests on.
    shift : float
        Its translation at the observed holes' centroid [m].
    angle : float
        Its rotation [rad].
    """

    transform: Pose
    observations: int
    shift: float
    angle: float


class CalibrationLearner(JsonDocument):
    """Learns a correction of the camera's calibration from the holes the search found; kept
    between runs as a JSON document (format ``hrca.camera_correction``: the settings and
    every observation, so that a reader can refit it; docs/file-formats.md).

    Parameters
    ----------
    max_shift : float
        Largest correction accepted [m].
    max_angle : float
        Largest turn accepted [rad].
    min_spread : float
        How far the observed holes must spread (RMS) across their main direction for a
        rotation to be fitted [m]: less, and the found holes' own errors (a few tenths of a
        millimetre) would turn it; holes along one line only give the mean offset.
    """

    def __init__(
        self, max_shift: float = 0.01, max_angle: float = np.radians(3.0), min_spread: float = 0.05
    ) -> None:
        self.max_shift = positive_float("max_shift", max_shift)
        self.max_angle = positive_float("max_angle", max_angle)
        self.min_spread = positive_float("min_spread", min_spread)
        self._seen: list[NDArray] = []
        self._found: list[NDArray] = []

    FORMAT = "hrca.camera_correction"

    def to_dict(self) -> dict[str, Any]:
        """The documented JSON form: settings, and the seen and found hole centres [m]."""
        return {
            "format": self.FORMAT,
            "version": self.VERSION,
            "max_shift_m": self.max_shift,
            "max_angle_rad": self.max_angle,
            "min_spread_m": self.min_spread,
            "observations": [
                {"seen_m": seen.tolist(), "found_m": found.tolist()}
                for seen, found in zip(self._seen, self._found, strict=True)
            ],
        }

    @classmethod
    def from_dict(cls, document: dict[str, Any]) -> CalibrationLearner:
        """Inverse of `to_dict`.

        Raises
        ------
        InvalidInputError, KeyError
            On a bad setting or observation (not three finite coordinates).
        """
        learner = cls(document["max_shift_m"], document["max_angle_rad"], document["min_spread_m"])
        for k, observation in enumerate(document["observations"]):
            seen = finite_array(f"observations[{k}].seen_m", observation["seen_m"], (3,))
            found = finite_array(f"observations[{k}].found_m", observation["found_m"], (3,))
            learner.observe(Pose(seen), Pose(found))
        return learner

    def reset(self) -> None:
        """Forget every observation: the camera's calibration is taken as it is again."""
        self._seen.clear()
        self._found.clear()

    def observe(self, seen: Pose, found: Pose) -> None:
        """A hole the camera saw at `seen`, found by contact at `found` (base frame)."""
        self._seen.append(np.asarray(seen.position, dtype=np.float64).copy())
        self._found.append(np.asarray(found.position, dtype=np.float64).copy())

    def correction(self) -> Correction:
        """The current correction (identity without observations)."""
        n = len(self._seen)
        if n == 0:
            return Correction(Pose(np.zeros(3)), 0, 0.0, 0.0)
        seen, found = np.array(self._seen), np.array(self._found)
        centre_seen, centre_found = seen.mean(axis=0), found.mean(axis=0)
        rotation = np.eye(3)
        # The spread across the second principal direction: collinear holes (one bar's) leave
        # the turn about their line unknown.
        spread = np.linalg.svd(seen - centre_seen, compute_uv=False)[1:2] / np.sqrt(n)
        if n >= 3 and spread.size and spread[0] >= self.min_spread:
            u, _, vt = np.linalg.svd((seen - centre_seen).T @ (found - centre_found))
            sign = np.sign(np.linalg.det(vt.T @ u.T))
            rotation = vt.T @ np.diag([1.0, 1.0, sign]) @ u.T
        transform = Pose.from_matrix(_homogeneous(rotation, centre_found - rotation @ centre_seen))
        shift = float(np.linalg.norm(transform.transform(centre_seen) - centre_seen))
        angle = float(quat_angle(transform.quaternion, np.array([1.0, 0.0, 0.0, 0.0])))
        if shift > self.max_shift or angle > self.max_angle:
            return Correction(Pose(np.zeros(3)), 0, 0.0, 0.0)
        return Correction(transform, n, shift, angle)

    def apply(self, T_base_hole: Pose) -> Pose:
        """The hole the camera saw at `T_base_hole`, corrected."""
        return self.correction().transform @ T_base_hole


def _homogeneous(rotation: NDArray, translation: NDArray) -> NDArray:
    matrix = np.eye(4)
    matrix[:3, :3], matrix[:3, 3] = rotation, translation
    return matrix
