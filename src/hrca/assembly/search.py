"""A force-guided search for a hole the bolt missed: pressed onto the bar's surface along the
hole's axis with a set force, the bolt's tip is moved on an outward Archimedean spiral around
where the hole was thought to be, until it drops into the opening; then it is pushed down to
the insertion depth. Bounded in force, distance and time: past a bound it stops with a
reason, and the caller backs off and holds.

Two ways to press, for the two kinds of robot:
- ``"admittance"``: the robot in position mode, the axial command moved each cycle by an
  admittance on the F/T sensor's axial force, ``dz = admittance · T · (F − F_set)`` (the
  KTC's force control on one axis); the only way on a MELFA, whose compliance the robot
  program sets and Mxt cannot switch. Laterally the tool follows the spiral stiffly, and while
  inserting it yields to the walls' push (a lateral admittance) so that it does not jam;
- ``"stiffness"``: the robot's stiffness mode (the twin's Cartesian spring) with a search
  stiffness, the spring's anchor held `force / k_axial` below the contact height.

All poses in the robot base frame, SI units; the hole's frame has z out of the bar.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hrca.devices import ForceTorqueSensor, Robot, RobotMode, RobotState, Wrench, stale
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_rotate
from hrca.validation import positive_float

MODES = ("admittance", "stiffness")


@dataclass(frozen=True)
class SearchSettings:
    """How the search presses, moves and gives up.

    Parameters
    ----------
    mode : str
        ``"admittance"`` (position mode and the F/T sensor) or ``"stiffness"``.
    force : float
        Pressing force along the hole's axis [N].
    pitch : float
        Radial step of the spiral per turn [m]: below the width the opening catches the tip
        over (its chamfer and clearance).
    speed : float
        Speed along the spiral [m/s].
    max_radius : float
        Farthest the spiral goes from where the hole was thought to be [m].
    max_time : float
        Longest search [s] (the insertion after it not included).
    drop : float
        How far the tip must sink below the height where it met the surface to count as in
        the opening [m].
    force_limit : float
        A contact force above it ends the search [N].
    insert_speed : float
        Speed down the hole once found [m/s].
    admittance : float
        Axial admittance of the admittance mode [m/(N·s)]; keep admittance · T · k_contact
        below 1 for the stiffest contact.
    lateral_admittance : float
        Lateral admittance while inserting, admittance mode [m/(N·s)].
    max_axial_speed : float
        Fastest axial motion the admittance may command [m/s].
    stiffness : tuple of 6 floats
        Stiffness of the stiffness mode during the search, tool frame [N/m ×3, N·m/rad ×3]:
        stiff across the axis (the tip follows the spiral against the friction of the
        pressing force), soft along it.
    """

    mode: str = "admittance"
    force: float = 5.0
    pitch: float = 0.001
    speed: float = 0.008
    max_radius: float = 0.007
    max_time: float = 30.0
    drop: float = 0.0006
    force_limit: float = 30.0
    insert_speed: float = 0.005
    admittance: float = 0.0015
    lateral_admittance: float = 0.0005
    max_axial_speed: float = 0.01
    stiffness: tuple[float, ...] = (3000.0, 3000.0, 500.0, 30.0, 30.0, 30.0)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInputError(f"search mode must be one of {MODES}, got {self.mode!r}")
        for name in (
            "force",
            "pitch",
            "speed",
            "max_radius",
            "max_time",
            "drop",
            "force_limit",
            "insert_speed",
            "admittance",
            "lateral_admittance",
            "max_axial_speed",
        ):
            positive_float(name, getattr(self, name))
        if self.force >= self.force_limit:
            raise InvalidInputError(
                f"the search force {self.force} N must be below its limit {self.force_limit} N"
            )


@dataclass(frozen=True)
class SearchResult:
    """How a search ended.

    Parameters
    ----------
    found : bool
        Whether the tip sank into an opening.
    T_base_hole : Pose, optional
        Where the opening was found: the estimate moved across its axis to where the tip
        sank, and along it to where the tip met the surface (None if not found).
    duration : float
        Time the search took [s], until found or given up.
    distance : float
        How far across the axis the opening was from the estimate [m] (where found).
    reason : str
        Why it ended.
    """

    found: bool
    T_base_hole: Pose | None
    duration: float
    distance: float
    reason: str


#: Why a search ends on a reading that cannot be trusted.
BROKEN = "the F/T reading is broken (NaN or saturated)"


def spiral_offset(travelled: float, pitch: float) -> np.ndarray:
    """The spiral's point (2,) [m] after `travelled` [m] along it: r = pitch · θ / 2π, the arc
    length s ≈ pitch · θ² / 4π (exact enough past the first turn)."""
    theta = math.sqrt(4.0 * math.pi * max(travelled, 0.0) / pitch)
    radius = pitch * theta / (2.0 * math.pi)
    return radius * np.array([math.cos(theta), math.sin(theta)])


class HoleSearch:
    """The search on one robot and its wrist sensor, around the hole estimate `T_base_hole`.

    Parameters
    ----------
    robot : Robot
    sensor : ForceTorqueSensor
        Tared so that its readings are contact forces.
    T_base_hole : Pose
        Where the hole was thought to be (origin at the opening's centre, z out of the bar).
    settings : SearchSettings
    on_cycle : callable, optional
        Called every cycle with (state, commanded pose, wrench).
    """

    def __init__(
        self,
        robot: Robot,
        sensor: ForceTorqueSensor,
        T_base_hole: Pose,
        settings: SearchSettings,
        on_cycle=None,
    ) -> None:
        self.robot, self.sensor, self.settings = robot, sensor, settings
        self.T_base_hole = T_base_hole
        self.on_cycle = on_cycle or (lambda state, command, wrench: None)
        self._axis = quat_rotate(T_base_hole.quaternion, [0.0, 0.0, 1.0])
        #: The pose commanded last (where a back-off starts from).
        self.last_command: Pose | None = None

    def axial_force(self, state: RobotState, wrench: Wrench) -> float:
        """The surface's push on the tool along the hole's axis [N] (> 0 while pressed)."""
        q_base_sensor = (state.tool @ self.sensor.T_tool_sensor).quaternion
        return float(quat_rotate(q_base_sensor, wrench.force) @ self._axis)

    def local(self, position: np.ndarray) -> np.ndarray:
        """`position` (3,) [m] in the hole's frame."""
        return self.T_base_hole.inverse().transform(position)

    def run(self, depth: float) -> SearchResult:
        """Search from where the tip is (the robot first holds there), then insert to `depth`
        [m] below the opening; the robot ends in the search's mode.

        Raises
        ------
        UnreachablePoseError, DeviceError
            From the robot, as in any motion.
        """
        s = self.settings
        if s.mode == "stiffness":
            self.robot.set_mode(RobotMode.STIFFNESS, np.asarray(s.stiffness))
        else:
            self.robot.set_mode(RobotMode.POSITION)
        held = self.robot.hold().tool  # from where the tip is, not where `start` pulled it
        self.last_command = held
        period = self.robot.period
        orientation = held.quaternion
        target = self.local(held.position)  # commanded tip in the hole frame
        contact: float | None = None
        travelled = 0.0
        time = 0.0
        while True:
            state = self.robot.state()
            wrench = self.sensor.read()
            force = self.axial_force(state, wrench)
            tip = self.local(state.tool.position)
            if wrench.broken:
                return self._end(False, None, time, BROKEN)
            if old := stale(wrench, state.time):
                return self._end(False, None, time, old)
            if np.linalg.norm(wrench.force) > s.force_limit:
                return self._end(False, None, time, f"contact force over {s.force_limit:g} N")
            if contact is None and force >= 0.8 * s.force:
                contact = tip[2]  # met the surface: the spiral starts here
            if contact is not None and tip[2] < contact - s.drop:
                # The opening is where the tip sank, at the height where it met the surface.
                found = self.T_base_hole @ Pose([tip[0], tip[1], contact])
                return self._insert(found, orientation, depth, time, target)
            if time > s.max_time:
                return self._end(False, None, time, f"no opening within {s.max_time:g} s")
            if contact is not None:
                travelled += s.speed * period
                lateral = spiral_offset(travelled, s.pitch)
                if np.linalg.norm(lateral) > s.max_radius:
                    reason = f"no opening within {1e3 * s.max_radius:g} mm of the estimate"
                    return self._end(False, None, time, reason)
                target[:2] = lateral
            target[2] = self._axial(target[2], force, contact, period)
            self._command(Pose(self.T_base_hole.transform(target), orientation), wrench)
            time += period

    def _axial(self, z: float, force: float, contact: float | None, period: float) -> float:
        """The next axial command [m, hole frame]: towards pressing with the set force, at
        most `max_axial_speed` away from the last."""
        s = self.settings
        if s.mode == "stiffness" and contact is not None:  # the spring's anchor below it
            step = contact - s.force / s.stiffness[2] - z
        else:
            step = s.admittance * period * (force - s.force)
        limit = s.max_axial_speed * period
        return z + float(np.clip(step, -limit, limit))

    def _insert(
        self, found: Pose, orientation, depth: float, time: float, target: np.ndarray
    ) -> SearchResult:
        """Push down the found opening to `depth` below it, in admittance mode yielding across
        the axis to the walls' push."""
        s = self.settings
        period = self.robot.period
        local = self.local(found.position)
        target = np.array([local[0], local[1], target[2]])
        descent = 0.0
        while True:
            state = self.robot.state()
            wrench = self.sensor.read()
            tip = self.local(state.tool.position)
            if tip[2] <= local[2] - depth:
                break
            if wrench.broken:
                return self._end(False, None, time, BROKEN)
            if old := stale(wrench, state.time):
                return self._end(False, None, time, old)
            if np.linalg.norm(wrench.force) > s.force_limit:
                return self._end(False, None, time, f"contact force over {s.force_limit:g} N")
            if descent > depth + 0.01:
                return self._end(False, None, time, "the bolt did not go down the opening")
            descent += s.insert_speed * period
            target[2] -= s.insert_speed * period
            if s.mode == "admittance":  # the walls' push on the tool, in the hole frame
                lateral = quat_rotate(
                    self.T_base_hole.inverse().quaternion,
                    quat_rotate((state.tool @ self.sensor.T_tool_sensor).quaternion, wrench.force),
                )
                target[:2] += s.lateral_admittance * period * lateral[:2]
            self._command(Pose(self.T_base_hole.transform(target), orientation), wrench)
        distance = float(np.hypot(local[0], local[1]))
        return SearchResult(True, found, time, distance, "found and inserted")

    def _command(self, command: Pose, wrench: Wrench) -> None:
        state = self.robot.command(command)
        self.last_command = command
        self.on_cycle(state, command, wrench)

    def _end(self, found: bool, hole: Pose | None, time: float, reason: str) -> SearchResult:
        return SearchResult(found, hole, time, 0.0, reason)
