"""The tool's weight as a wrist F/T sensor sees it, estimated from a few static poses.

At rest the sensor reads its bias plus the tool's weight: force ``m Rᵀ g + f0`` and torque
``c × (m Rᵀ g) + t0``, R the sensor's orientation in the base frame, g gravity, m the mass
and c the centre of mass in the sensor frame. Both are linear in the unknowns, so two least
squares problems give m, f0, then c, t0. At least three poses whose sensor z axes point in
different directions are needed (the more different, the better conditioned).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from hrca.control.admittance import GRAVITY, ToolLoad
from hrca.errors import InvalidInputError
from hrca.geometry import quat_normalize, quat_to_matrix
from hrca.validation import finite_array


def skew(v: np.ndarray) -> np.ndarray:
    """Matrices (..., 3, 3) with skew(v) w = v × w."""
    zero = np.zeros(v.shape[:-1])
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack(
        (np.stack((zero, -z, y), -1), np.stack((z, zero, -x), -1), np.stack((-y, x, zero), -1)),
        -2,
    )


def estimate_tool_load(
    q_base_sensor: ArrayLike, wrenches: ArrayLike
) -> tuple[ToolLoad, np.ndarray]:
    """Mass and centre of mass of the tool, and the sensor bias (6,), from K ≥ 3 static
    readings: sensor orientations (K, 4) (w, x, y, z, base frame) and wrenches (K, 6)
    [N, N·m, sensor frame].

    Raises
    ------
    InvalidInputError
        For mismatched shapes, fewer than 3 poses, or poses too alike to separate the weight
        from the bias.
    """
    quaternions = quat_normalize(finite_array("q_base_sensor", q_base_sensor, (None, 4)))
    wrenches = finite_array("wrenches", wrenches, (quaternions.shape[0], 6))
    k = quaternions.shape[0]
    if k < 3:
        raise InvalidInputError(f"estimating the tool load needs ≥ 3 static poses, got {k}")
    gravity = np.einsum("kji,j->ki", quat_to_matrix(quaternions), GRAVITY)  # Rᵀ g, (K, 3)
    # Forces: f = m (Rᵀ g) + f0 → unknowns [m, f0].
    design = np.zeros((3 * k, 4))
    design[:, 0] = gravity.ravel()
    design[:, 1:] = np.tile(np.eye(3), (k, 1))
    if np.linalg.matrix_rank(design, tol=1e-6 * np.abs(design).max()) < 4:
        raise InvalidInputError("the poses are too alike to tell the weight from the bias")
    solution, *_ = np.linalg.lstsq(design, wrenches[:, :3].ravel(), rcond=None)
    mass, force_bias = solution[0], solution[1:]
    # Torques: t = c × (m Rᵀ g) + t0 = −skew(m Rᵀ g) c + t0 → unknowns [c, t0].
    design = np.zeros((3 * k, 6))
    design[:, :3] = -skew(mass * gravity).reshape(3 * k, 3)
    design[:, 3:] = np.tile(np.eye(3), (k, 1))
    if np.linalg.matrix_rank(design, tol=1e-6 * max(np.abs(design).max(), 1e-12)) < 6:
        raise InvalidInputError(
            "the poses are too alike (or the tool too light) to find its centre of mass"
        )
    solution, *_ = np.linalg.lstsq(design, wrenches[:, 3:].ravel(), rcond=None)
    load = ToolLoad(float(mass), solution[:3])
    return load, np.concatenate((force_bias, solution[3:]))
