"""The robot's own teach mode, the baseline of the paper's Tables I and II: with the servos off
(brakes released, gravity held by the controller), the person back-drives every motor through
its reducer. There is no F/T sensor and no admittance: what the hand feels is the drive train.

Per joint the drive train is a Coulomb friction τ_c [N·m] (the reducer's back-driving torque
plus the motor's bearing, seal and brake drag, all seen at the output), a viscous friction
b [N·m·s/rad] (lubricant churning, ∝ ratio² on the motor side) and the rotor inertia reflected
through the reducer, the armature ``ratio² × J_rotor`` [kg·m²]. A joint stays put while the
load on it is below τ_c, so the arm as a whole stays put while every component of ``Jᵀ w`` is,
for the hand's wrench w at the tool.

The numbers (`DRIVE_TRAIN`) are for a 5 kg-payload 6-axis arm like the MELFA RV-5AS-D:
cycloidal (RV-type) reducers of ratio 121 on J1/J2, harmonic drives of ratio ~100 on J3–J6,
AC servomotors of 50–400 W with brakes (rotor inertias 0.05–0.45 × 10⁻⁴ kg·m², catalogue
order). The back-driving torques are the catalogue order of a reducer's starting torque at its
input times the ratio (0.15–0.25 N·m × 121 ≈ 20–30 N·m for the RV reducers; 2–5 N·m for the
small harmonic drives) plus the motor side (~0.02–0.05 N·m × ratio): 20, 20, 16 N·m on the
main axes and 4, 4, 2 N·m on the wrist. They are representative, not measured on the
RV-5AS-D; the paper reports that its operators needed more than 50 N in the native teach
mode (against ~12 N with the KTC).

Static: a pure force f along a unit direction d at a point of the tool starts the arm moving
when the first joint slips, at ``|f| = min_i τ_c,i / |(J_vᵀ d)_i|`` (`breakaway_force`, J the
Jacobian of that point). Pushed at the bolt's tip, 0.26 m below the wrist, the wrist slips
first (15–17 N sideways, 38 N down in the cell's home pose); held at the gripper body 0.2 m
up the tool, as a person holds it in this mode, 66, 44 and 38 N. Translating the tool along d
without turning it needs, by virtual work, a force along d of ``Σ_i τ_c,i |(J⁻¹ [d; 0])_i|``
(`translation_force`: 81, 49 and 50 N there): a person pushing the tool where they want it
to go feels that, and then the viscous torques and the armature (several kg of reflected
mass at the tool) on top while it moves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hrca.errors import InvalidInputError
from hrca.validation import finite_array


@dataclass(frozen=True)
class DriveTrain:
    """Drive-train friction and inertia of each of the 6 joints, seen at the joint output.

    Parameters
    ----------
    coulomb : tuple of float, (6,)
        Coulomb (breakaway and sliding) friction torque [N·m].
    viscous : tuple of float, (6,)
        Viscous friction [N·m·s/rad].
    gear_ratio : tuple of float, (6,)
        Reducer ratio (motor turns per joint turn).
    rotor_inertia : tuple of float, (6,)
        Inertia of the motor's rotor (with brake and the reducer's input), motor side [kg·m²].
    """

    coulomb: tuple[float, ...] = (20.0, 20.0, 16.0, 4.0, 4.0, 2.0)
    viscous: tuple[float, ...] = (4.0, 4.0, 2.5, 0.8, 0.8, 0.4)
    gear_ratio: tuple[float, ...] = (121.0, 121.0, 101.0, 100.0, 100.0, 100.0)
    rotor_inertia: tuple[float, ...] = (0.45e-4, 0.45e-4, 0.25e-4, 0.09e-4, 0.09e-4, 0.05e-4)

    def __post_init__(self) -> None:
        for name in ("coulomb", "viscous", "gear_ratio", "rotor_inertia"):
            values = finite_array(name, getattr(self, name), (6,))
            if np.any(values < 0.0):
                raise InvalidInputError(f"{name} must be ≥ 0 for each joint, got {values}")
            object.__setattr__(self, name, tuple(float(v) for v in values))

    @property
    def armature(self) -> NDArray:
        """Reflected rotor inertia ``gear_ratio² × rotor_inertia`` (6,) [kg·m²]."""
        return np.square(self.gear_ratio) * np.asarray(self.rotor_inertia)

    def breakaway_force(self, jacobian: ArrayLike, direction: ArrayLike) -> float:
        """Smallest pure force [N] at the tool along `direction` that makes a joint slip.

        Parameters
        ----------
        jacobian : array_like, (6, 6)
            The tool Jacobian, base frame, rows linear then angular (as from mj_jacSite).
        direction : array_like, (3,)
            Direction of the force, base frame, any length.

        Returns
        -------
        float
            The force [N] (inf if no joint is loaded by it).
        """
        jacobian, d = _checked(jacobian, direction)
        load = np.abs(jacobian[:3].T @ d)  # joint torques per newton [N·m/N]
        coulomb = np.asarray(self.coulomb)
        moving = load > 1e-12
        if not np.any(moving):
            return float("inf")
        return float(np.min(coulomb[moving] / load[moving]))

    def translation_force(self, jacobian: ArrayLike, direction: ArrayLike) -> float:
        """Force [N] along `direction` needed to start translating the tool along it.

        Without turning the tool: virtual work against the Coulomb torques.

        Parameters
        ----------
        jacobian : array_like, (6, 6)
            The tool Jacobian, base frame, linear rows first.
        direction : array_like, (3,)
            Direction of the translation, base frame, any length.

        Raises
        ------
        InvalidInputError
            If the Jacobian is singular.
        """
        jacobian, d = _checked(jacobian, direction)
        try:
            joint_rates = np.linalg.solve(jacobian, np.concatenate((d, np.zeros(3))))
        except np.linalg.LinAlgError as error:
            raise InvalidInputError(
                "the Jacobian is singular: the arm is in a singularity"
            ) from error
        return float(np.abs(joint_rates) @ np.asarray(self.coulomb))


def _checked(jacobian: ArrayLike, direction: ArrayLike) -> tuple[NDArray, NDArray]:
    jacobian = finite_array("jacobian", jacobian, (6, 6))
    d = finite_array("direction", direction, (3,))
    norm = np.linalg.norm(d)
    if norm < 1e-12:
        raise InvalidInputError("direction must be a non-zero vector (3,)")
    return jacobian, d / norm


#: The drive train of the paper's robot class, back-driven in its native teach mode (see the
#: module docstring).
DRIVE_TRAIN = DriveTrain()
