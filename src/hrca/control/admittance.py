"""The admittance kinesthetic teaching controller (KTC) of Jha et al.: the person pushes the
tool, the wrist F/T sensor measures it, and a position-controlled robot is commanded

    x_c[k+1] = x_r[k] ⊕ (Ks⁻¹ + Ka·T) f[k],        x_r[k+1] = x_c[k+1] ⊖ Ks⁻¹ f[k]

with diagonal stiffness Ks (the tool yields Ks⁻¹ f while pushed and springs back when let go)
and accommodation Ka (a velocity Ka f, integrated into the reference pose x_r), T the control
period, f the wrench in the control frame (axes of the tool or of the base, origin at the
TCP), ⊕ a displacement [m] and rotation vector [rad] applied on SE(3) (orientation by the
exponential map, never by adding angles).

The wrench pipeline, in order: raw sensor wrench → minus bias (tare, blended in without a
jump) → minus the tool's weight (mass and centre of mass, see `hrca.control.gravity`) →
sensor frame to control frame → 2nd-order Butterworth low-pass → minus the setpoint (force
control) → deadband → DoF mask. Then the law, then the safety limits (`SafetyLimits`): tool
speed and acceleration caps, a workspace box, a force limit, stale, saturated or NaN
readings.

The numeric core is one compiled function, so a step costs microseconds. It reads the
controller's constants from one record of `_PARAMETERS`, keeps its memory in one record of
`_STATE` and writes its result into one record of `_OUTPUT` (numpy structured dtypes, which
numba compiles to fixed offsets); the quaternion algebra is that of `hrca.geometry._kernels`.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.signal import butter

from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.geometry._kernels import (
    canonical,
    conjugate,
    cross,
    exp,
    log,
    multiply,
    normalize,
    quat_of,
    rotate,
    rotate_inverse,
    vector_of,
)
from hrca.validation import finite_array, positive_float


class ControlFrame(enum.IntEnum):
    """Axes in which the wrench is taken and the displacement applied (origin at the TCP)."""

    TOOL = 0
    BASE = 1


class Stop(enum.IntFlag):
    """Why the controller stopped (or held) the robot; NONE while it runs."""

    NONE = 0
    NAN_INPUT = 1
    STALE_READING = 2
    SATURATED_READING = 4
    FORCE_LIMIT = 8


class Limit(enum.IntFlag):
    """Limits that shaped this step's command (the robot keeps moving)."""

    NONE = 0
    SPEED = 1
    ACCELERATION = 2
    WORKSPACE = 4


# The flags as plain integers, for the compiled step (which returns stop | limits << 8).
_NAN_INPUT = int(Stop.NAN_INPUT)
_STALE_READING = int(Stop.STALE_READING)
_SATURATED_READING = int(Stop.SATURATED_READING)
_FORCE_LIMIT = int(Stop.FORCE_LIMIT)
_SPEED = int(Limit.SPEED)
_ACCELERATION = int(Limit.ACCELERATION)
_WORKSPACE = int(Limit.WORKSPACE)
_LIMIT_SHIFT = 8


@dataclass(frozen=True)
class SafetyLimits:
    """Limits enforced by the controller (defence in depth, never a replacement for the
    robot's own safety functions).

    Parameters
    ----------
    speed : float
        Tool speed cap [m/s] (ISO 10218 reduced speed 0.25 m/s).
    angular_speed : float
        Tool angular speed cap [rad/s].
    acceleration : float
        Cap on the change of the commanded velocity [m/s²].
    angular_acceleration : float
        Cap on the change of the commanded angular velocity [rad/s²].
    workspace : tuple of two (x, y, z)
        Box [m] in the base frame, lower and upper corner, that the command stays in.
    force_limit : float
        A compensated force beyond it [N] stops the robot (ISO/TS 15066 quasi-static limit
        for the hand: 140 N).
    torque_limit : float
        A compensated torque beyond it [N·m] stops the robot.
    max_age : float
        A reading older than this [s] stops the robot.
    """

    speed: float = 0.25
    angular_speed: float = 1.0
    acceleration: float = 2.0
    angular_acceleration: float = 8.0
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.15, -0.6, 0.02),
        (0.85, 0.6, 0.9),
    )
    force_limit: float = 140.0
    torque_limit: float = 15.0
    max_age: float = 0.02


@dataclass(frozen=True)
class KTCGains:
    """Gains and signal conditioning of the KTC.

    Parameters
    ----------
    stiffness : tuple of 6 float
        Ks [N/m ×3, N·m/rad ×3], > 0.
    accommodation : tuple of 6 float
        Ka [m/(N·s) ×3, rad/(N·m·s) ×3], ≥ 0.
    dofs : tuple of 6 bool
        Which of x, y, z, rx, ry, rz follow the push.
    frame : ControlFrame
        The control frame.
    cutoff_hz : float or None
        Low-pass cut-off [Hz], below the control rate's Nyquist frequency (None: no filter).
    deadband : tuple of 2 float
        Force [N] and torque [N·m] below which the push counts as none.
    bias_blend : float
        Time constant [s] with which a new tare blends in.
    setpoint : tuple of 6 float
        The wrench [N, N·m] on the tool, control frame, that the controller regulates to
        (force control: an axis moves until the surroundings push back with it; e.g. +5 N
        on z holds a pen on a board below with 5 N), zero on the hand-guided axes.

    Raises
    ------
    InvalidInputError
        If a value is out of its range or has the wrong length.
    """

    stiffness: tuple[float, ...] = (2000.0, 2000.0, 2000.0, 60.0, 60.0, 60.0)
    accommodation: tuple[float, ...] = (0.012, 0.012, 0.012, 0.25, 0.25, 0.25)
    dofs: tuple[bool, ...] = (True,) * 6
    frame: ControlFrame = ControlFrame.BASE
    cutoff_hz: float | None = 15.0
    deadband: tuple[float, float] = (1.0, 0.05)
    bias_blend: float = 0.5
    setpoint: tuple[float, ...] = (0.0,) * 6

    def __post_init__(self) -> None:
        stiffness = finite_array("stiffness", self.stiffness, (6,))
        accommodation = finite_array("accommodation", self.accommodation, (6,))
        if np.any(stiffness <= 0):
            raise InvalidInputError(f"stiffness must be > 0 on every axis, got {stiffness}")
        if np.any(accommodation < 0):
            raise InvalidInputError(f"accommodation must be ≥ 0, got {accommodation}")
        if len(self.dofs) != 6:
            raise InvalidInputError(f"dofs must have 6 flags, got {len(self.dofs)}")
        deadband = finite_array("deadband", self.deadband, (2,))
        if np.any(deadband < 0):
            raise InvalidInputError(f"deadband must be ≥ 0, got {deadband}")
        if self.cutoff_hz is not None:
            positive_float("cutoff_hz", self.cutoff_hz)
        positive_float("bias_blend", self.bias_blend)
        finite_array("setpoint", self.setpoint, (6,))


@dataclass
class KTCStep:
    """What one step decided.

    Parameters
    ----------
    command : Pose
        The commanded tool pose ``T_base_tool``.
    wrench : ndarray, shape (6,)
        The conditioned wrench [N, N·m] in the control frame (zero when stopped).
    stop : Stop
        Why the controller is stopped, or Stop.NONE.
    limits : Limit
        The limits this step's command met.
    """

    command: Pose
    wrench: NDArray
    stop: Stop
    limits: Limit


@dataclass
class ToolLoad:
    """The tool below the sensor.

    Parameters
    ----------
    mass : float
        Mass [kg].
    centre_of_mass : ndarray, shape (3,)
        Centre of mass [m] in the sensor frame.
    """

    mass: float = 0.0
    centre_of_mass: NDArray = field(default_factory=lambda: np.zeros(3))


GRAVITY = np.array([0.0, 0.0, -9.81])

#: The constants of the compiled step (one record): ``compliance`` Ks⁻¹ (6,) [m/N ×3,
#: rad/(N·m) ×3]; ``accommodation_step`` Ka·T (6,) [m/N ×3, rad/(N·m) ×3]; ``dofs`` (6,) 1 on
#: an axis that follows the push, else 0; ``lowpass_b0`` … ``lowpass_a2`` the biquad
#: coefficients (a0 = 1); ``deadband_force`` [N], ``deadband_torque`` [N·m]; ``setpoint`` (6,)
#: [N, N·m]; ``max_translation_step`` speed·T [m], ``max_rotation_step`` angular speed·T [rad],
#: ``max_translation_change`` acceleration·T² [m], ``max_rotation_change`` angular
#: acceleration·T² [rad] (caps per step); ``force_limit`` [N], ``torque_limit`` [N·m];
#: ``max_age`` [s]; ``base_frame`` the control frame has the base's axes (else the tool's);
#: ``bias_blend`` the fraction of the way to its target the bias moves per step (T over the
#: blend time constant, at most 1); ``workspace_low``, ``workspace_high`` (3,) [m] base frame;
#: ``p_tool_sensor`` (3,) [m], ``q_tool_sensor`` (4,): the sensor frame in the tool frame;
#: ``gravity`` (3,) [m/s²] base frame; ``tool_mass`` [kg] and ``p_sensor_com`` (3,) [m], the
#: tool's centre of mass in the sensor frame.
_PARAMETERS = np.dtype(
    [
        ("compliance", "f8", 6),
        ("accommodation_step", "f8", 6),
        ("dofs", "f8", 6),
        ("lowpass_b0", "f8"),
        ("lowpass_b1", "f8"),
        ("lowpass_b2", "f8"),
        ("lowpass_a1", "f8"),
        ("lowpass_a2", "f8"),
        ("deadband_force", "f8"),
        ("deadband_torque", "f8"),
        ("setpoint", "f8", 6),
        ("max_translation_step", "f8"),
        ("max_rotation_step", "f8"),
        ("max_translation_change", "f8"),
        ("max_rotation_change", "f8"),
        ("force_limit", "f8"),
        ("torque_limit", "f8"),
        ("max_age", "f8"),
        ("base_frame", "?"),
        ("bias_blend", "f8"),
        ("workspace_low", "f8", 3),
        ("workspace_high", "f8", 3),
        ("p_tool_sensor", "f8", 3),
        ("q_tool_sensor", "f8", 4),
        ("gravity", "f8", 3),
        ("tool_mass", "f8"),
        ("p_sensor_com", "f8", 3),
    ]
)

#: The memory of the compiled step (one record): the reference pose x_r
#: (``reference_position`` (3,) [m], ``reference_quaternion`` (4,), base frame); the last
#: command x_c (``command_position``, ``command_quaternion``); the last command step
#: (velocity × T, control frame: ``translation_step`` (3,) [m], ``rotation_step`` (3,) [rad]);
#: ``bias`` (6,) [N, N·m] sensor frame and the ``bias_target`` it blends to; the low-pass
#: state ``lowpass_s1``, ``lowpass_s2`` (6,) (direct form II transposed).
_STATE = np.dtype(
    [
        ("reference_position", "f8", 3),
        ("reference_quaternion", "f8", 4),
        ("command_position", "f8", 3),
        ("command_quaternion", "f8", 4),
        ("translation_step", "f8", 3),
        ("rotation_step", "f8", 3),
        ("bias", "f8", 6),
        ("bias_target", "f8", 6),
        ("lowpass_s1", "f8", 6),
        ("lowpass_s2", "f8", 6),
    ]
)

#: What the compiled step writes (one record): the command (``position`` (3,) [m],
#: ``quaternion`` (4,), base frame) and the conditioned ``wrench`` (6,) [N, N·m], control frame.
_OUTPUT = np.dtype([("position", "f8", 3), ("quaternion", "f8", 4), ("wrench", "f8", 6)])


class AdmittanceController:
    """The KTC for one robot and sensor.

    Parameters
    ----------
    gains : KTCGains
        Gains and signal conditioning.
    limits : SafetyLimits
        The limits to enforce.
    period : float
        Control period T [s] (the robot's).
    T_tool_sensor : Pose
        The sensor frame in the tool frame.
    load : ToolLoad, optional
        The tool's weight to compensate (default: none).

    Raises
    ------
    InvalidInputError
        If the period is not positive or the cut-off is not below the Nyquist frequency.
    """

    def __init__(
        self,
        gains: KTCGains,
        limits: SafetyLimits,
        period: float,
        T_tool_sensor: Pose,
        load: ToolLoad | None = None,
    ) -> None:
        self.gains = gains
        self.limits = limits
        self.period = positive_float("period", period)
        self.T_tool_sensor = T_tool_sensor
        nyquist = 0.5 / self.period
        if gains.cutoff_hz is None:
            b, a = np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
        elif gains.cutoff_hz >= nyquist:
            raise InvalidInputError(
                f"cutoff_hz must be below the control rate's Nyquist frequency {nyquist:.1f} Hz"
            )
        else:
            b, a = butter(2, gains.cutoff_hz, fs=1.0 / self.period)
        self._parameters = np.zeros(1, _PARAMETERS)
        p = self._parameters[0]
        p["compliance"] = 1.0 / np.asarray(gains.stiffness, float)
        p["accommodation_step"] = np.asarray(gains.accommodation, float) * self.period
        p["dofs"] = np.asarray(gains.dofs, float)
        p["lowpass_b0"], p["lowpass_b1"], p["lowpass_b2"] = b
        p["lowpass_a1"], p["lowpass_a2"] = a[1:]
        p["deadband_force"], p["deadband_torque"] = gains.deadband
        p["setpoint"] = np.asarray(gains.setpoint, float)
        p["max_translation_step"] = limits.speed * self.period
        p["max_rotation_step"] = limits.angular_speed * self.period
        p["max_translation_change"] = limits.acceleration * self.period**2
        p["max_rotation_change"] = limits.angular_acceleration * self.period**2
        p["force_limit"] = limits.force_limit
        p["torque_limit"] = limits.torque_limit
        p["max_age"] = limits.max_age
        p["base_frame"] = gains.frame == ControlFrame.BASE
        p["bias_blend"] = min(self.period / gains.bias_blend, 1.0)
        p["workspace_low"], p["workspace_high"] = limits.workspace
        p["p_tool_sensor"] = T_tool_sensor.position
        p["q_tool_sensor"] = T_tool_sensor.quaternion
        p["gravity"] = GRAVITY
        self._state = np.zeros(1, _STATE)
        self._stopped = Stop.NONE
        self.set_load(load or ToolLoad())

    def reset(self, T_base_tool: Pose) -> None:
        """Start from the measured pose, at rest, with no push, and clear any stop; the tare
        is kept (fully blended in).

        Parameters
        ----------
        T_base_tool : Pose
            The measured tool pose.
        """
        bias = self._state[0]["bias_target"].copy()
        self._state = np.zeros(1, _STATE)
        s = self._state[0]
        s["reference_position"] = s["command_position"] = T_base_tool.position
        s["reference_quaternion"] = s["command_quaternion"] = T_base_tool.quaternion
        s["bias"] = s["bias_target"] = bias
        self._stopped = Stop.NONE

    @property
    def stopped(self) -> Stop:
        """Why the controller is stopped (latched until `reset`), or Stop.NONE."""
        return self._stopped

    def set_load(self, load: ToolLoad) -> None:
        """Compensate another tool weight from now on.

        Parameters
        ----------
        load : ToolLoad
            The tool below the sensor.
        """
        self.load = load
        p = self._parameters[0]
        p["tool_mass"] = load.mass
        p["p_sensor_com"] = load.centre_of_mass

    def tare(self, wrench_raw: NDArray, T_base_tool: Pose) -> None:
        """Zero the push on a reading taken with no one touching the tool.

        The bias is what is left after the tool's weight; it blends in over
        `KTCGains.bias_blend`, so taring while pushed does not jump the robot.

        Parameters
        ----------
        wrench_raw : ndarray, shape (6,)
            The raw reading [N, N·m], sensor frame.
        T_base_tool : Pose
            The tool pose at the reading.

        Raises
        ------
        InvalidInputError
            If the reading has the wrong shape or is not finite.
        """
        wrench_raw = finite_array("wrench_raw", wrench_raw, (6,))
        load = np.concatenate(([self.load.mass], self.load.centre_of_mass))
        gravity = tool_weight(load, T_base_tool.quaternion, self.T_tool_sensor.quaternion)
        self._state[0]["bias_target"] = wrench_raw - gravity

    def step(self, T_base_tool: Pose, wrench_raw: NDArray, age: float, saturated: bool) -> KTCStep:
        """One control cycle. Once stopped, it holds the last command.

        Parameters
        ----------
        T_base_tool : Pose
            The measured tool pose.
        wrench_raw : ndarray, shape (6,)
            The raw sensor reading [N, N·m], sensor frame.
        age : float
            The reading's age [s].
        saturated : bool
            Whether the sensor reported saturation.

        Returns
        -------
        KTCStep
            The next command and why it is what it is.

        Raises
        ------
        InvalidInputError
            If the wrench does not have shape (6,).
        """
        wrench = np.asarray(wrench_raw, dtype=np.float64)
        if wrench.shape != (6,):
            raise InvalidInputError(f"wrench_raw must have shape (6,), got {wrench.shape}")
        out = np.empty(1, _OUTPUT)
        code = _ktc_step(
            self._state,
            self._parameters,
            T_base_tool.position,
            T_base_tool.quaternion,
            wrench,
            float(age),
            bool(saturated),
            int(self._stopped),
            out,
        )
        if code:
            self._stopped |= Stop(code & ((1 << _LIMIT_SHIFT) - 1))
            limits = Limit(code >> _LIMIT_SHIFT)
        else:
            limits = Limit.NONE
        result = out[0]
        command = Pose.trusted(result["position"], result["quaternion"])
        return KTCStep(command, result["wrench"], self._stopped, limits)


def tool_weight(load: NDArray, q_base_tool: NDArray, q_tool_sensor: NDArray) -> NDArray:
    """The tool's weight as the sensor reads it.

    Parameters
    ----------
    load : ndarray, shape (4,)
        Mass [kg], then the centre of mass (3,) [m] in the sensor frame.
    q_base_tool : ndarray, shape (4,)
        The tool's orientation in the base frame (w, x, y, z).
    q_tool_sensor : ndarray, shape (4,)
        The sensor's orientation in the tool frame (w, x, y, z).

    Returns
    -------
    ndarray, shape (6,)
        Force [N] and torque [N·m], sensor frame.
    """
    load = np.asarray(load, dtype=np.float64)
    force, torque = _gravity_wrench(
        float(load[0]),
        tuple(load[1:4]),
        tuple(np.asarray(q_base_tool, dtype=np.float64)),
        tuple(np.asarray(q_tool_sensor, dtype=np.float64)),
        tuple(GRAVITY),
    )
    return np.array(force + torque)


@njit(cache=True, inline="always")
def _gravity_wrench(mass, p_sensor_com, q_base_tool, q_tool_sensor, gravity):
    """Weight of the tool in the sensor frame: force m R_base_sensorᵀ g, torque c × force.

    Parameters
    ----------
    mass : float
        [kg].
    p_sensor_com : tuple of 3 float
        Centre of mass [m], sensor frame.
    q_base_tool, q_tool_sensor : tuple of 4 float
        Unit quaternions (w, x, y, z).
    gravity : tuple of 3 float
        [m/s²], base frame.

    Returns
    -------
    force, torque : tuple of 3 float
        [N], [N·m], sensor frame.
    """
    q_base_sensor = multiply(q_base_tool, q_tool_sensor)
    weight = rotate_inverse(
        q_base_sensor, (mass * gravity[0], mass * gravity[1], mass * gravity[2])
    )
    return weight, cross(p_sensor_com, weight)


@njit(cache=True, inline="always")
def _per_axis(gains, wrench):
    """gains (6,) × wrench (6,) split into a translation and a rotation part (3-tuples)."""
    return (
        (gains[0] * wrench[0], gains[1] * wrench[1], gains[2] * wrench[2]),
        (gains[3] * wrench[3], gains[4] * wrench[4], gains[5] * wrench[5]),
    )


@njit(cache=True, inline="always")
def _displace(position, quaternion, translation, rotation, base):
    """A pose moved by a displacement and a rotation vector in the control frame.

    Parameters
    ----------
    position : tuple of 3 float
        [m], base frame.
    quaternion : tuple of 4 float
        Unit quaternion (w, x, y, z), base frame.
    translation : tuple of 3 float
        Displacement [m], control frame.
    rotation : tuple of 3 float
        Rotation vector [rad], control frame.
    base : bool
        The control frame has the base's axes (else the tool's).

    Returns
    -------
    position : tuple of 3 float
    quaternion : tuple of 4 float
        Renormalised.
    """
    turn = exp((0.5 * rotation[0], 0.5 * rotation[1], 0.5 * rotation[2]))
    if base:
        moved = translation
        turned = multiply(turn, quaternion)
    else:
        moved = rotate(quaternion, translation)
        turned = multiply(quaternion, turn)
    moved_position = (position[0] + moved[0], position[1] + moved[1], position[2] + moved[2])
    return moved_position, normalize(turned)


@njit(cache=True, inline="always")
def _difference(position_a, quaternion_a, position_b, quaternion_b, base):
    """a ⊖ b: the displacement and rotation vector, in the control frame at b, that take
    pose b to pose a (the arguments as those of `_displace`).

    Returns
    -------
    translation : tuple of 3 float
        [m].
    rotation : tuple of 3 float
        The shortest rotation vector [rad].
    """
    d = (
        position_a[0] - position_b[0],
        position_a[1] - position_b[1],
        position_a[2] - position_b[2],
    )
    inverse = conjugate(quaternion_b)
    if base:
        translation = d
        relative = multiply(quaternion_a, inverse)
    else:
        translation = rotate_inverse(quaternion_b, d)
        relative = multiply(inverse, quaternion_a)
    v = log(canonical(relative))
    return translation, (2.0 * v[0], 2.0 * v[1], 2.0 * v[2])


@njit(cache=True, inline="always")
def _cap(step, previous, most, change):
    """Limit a step's change from the previous step to `change`, then its length to `most`.

    Parameters
    ----------
    step, previous : tuple of 3 float
        This and the last command step (translation [m] or rotation vector [rad]).
    most, change : float
        The caps, same unit.

    Returns
    -------
    step : tuple of 3 float
        The capped step.
    flags : int
        Limit.ACCELERATION | Limit.SPEED as they applied.
    """
    flags = 0
    dx, dy, dz = step[0] - previous[0], step[1] - previous[1], step[2] - previous[2]
    jump = math.sqrt(dx * dx + dy * dy + dz * dz)
    if jump > change:
        scale = change / jump
        step = (previous[0] + dx * scale, previous[1] + dy * scale, previous[2] + dz * scale)
        flags |= _ACCELERATION
    length = math.sqrt(step[0] * step[0] + step[1] * step[1] + step[2] * step[2])
    if length > most:
        scale = most / length
        step = (step[0] * scale, step[1] * scale, step[2] * scale)
        flags |= _SPEED
    return step, flags


@njit(cache=True, inline="always")
def _hold(s, o):
    """Write the last command and a zero wrench to the output record o (state record s)."""
    o.position[:] = s.command_position
    o.quaternion[:] = s.command_quaternion
    o.wrench[:] = 0.0


@njit(cache=True)
def _ktc_step(state, parameters, position, quaternion, wrench, age, saturated, stopped, out):
    """The KTC's numeric core (see the module docstring).

    Parameters
    ----------
    state : array of _STATE, shape (1,)
        Updated in place.
    parameters : array of _PARAMETERS, shape (1,)
    position : array, shape (3,)
        Measured tool position [m], base frame.
    quaternion : array, shape (4,)
        Measured tool orientation (w, x, y, z), base frame.
    wrench : array, shape (6,)
        Raw sensor reading [N, N·m], sensor frame.
    age : float
        The reading's age [s].
    saturated : bool
        The sensor reported saturation.
    stopped : int
        The controller's latched `Stop` flags.
    out : array of _OUTPUT, shape (1,)
        Written: the command and the conditioned wrench.

    Returns
    -------
    int
        ``stop | limits << 8`` (`Stop` and `Limit` flags).
    """
    s = state[0]
    p = parameters[0]
    o = out[0]
    stop = 0
    limits = 0
    for k in range(6):
        if not np.isfinite(wrench[k]):
            stop |= _NAN_INPUT
    for k in range(3):
        if not np.isfinite(position[k]):
            stop |= _NAN_INPUT
    for k in range(4):
        if not np.isfinite(quaternion[k]):
            stop |= _NAN_INPUT
    if stop == 0 and age > p.max_age:
        stop |= _STALE_READING
    if stop == 0 and saturated:
        stop |= _SATURATED_READING
    if stop != 0 or stopped != 0:
        _hold(s, o)
        return stop
    q_base_tool = quat_of(quaternion)
    q_tool_sensor = quat_of(p.q_tool_sensor)
    # The bias approaches its target with time constant bias_blend.
    for k in range(6):
        s.bias[k] += p.bias_blend * (s.bias_target[k] - s.bias[k])
    # Raw − bias − tool weight, in the sensor frame.
    weight, weight_torque = _gravity_wrench(
        p.tool_mass, vector_of(p.p_sensor_com), q_base_tool, q_tool_sensor, vector_of(p.gravity)
    )
    f_s = (
        wrench[0] - s.bias[0] - weight[0],
        wrench[1] - s.bias[1] - weight[1],
        wrench[2] - s.bias[2] - weight[2],
    )
    t_s = (
        wrench[3] - s.bias[3] - weight_torque[0],
        wrench[4] - s.bias[4] - weight_torque[1],
        wrench[5] - s.bias[5] - weight_torque[2],
    )
    # Force limit on the compensated wrench.
    force = math.sqrt(f_s[0] * f_s[0] + f_s[1] * f_s[1] + f_s[2] * f_s[2])
    torque = math.sqrt(t_s[0] * t_s[0] + t_s[1] * t_s[1] + t_s[2] * t_s[2])
    if force > p.force_limit or torque > p.torque_limit:
        _hold(s, o)
        return _FORCE_LIMIT
    # Sensor frame → control frame (origin at the TCP): tool axes, then base axes if asked.
    f_t = rotate(q_tool_sensor, f_s)
    t_t = rotate(q_tool_sensor, t_s)
    lever = cross(vector_of(p.p_tool_sensor), f_t)
    t_t = (t_t[0] + lever[0], t_t[1] + lever[1], t_t[2] + lever[2])
    base = p.base_frame
    if base:
        f_t = rotate(q_base_tool, f_t)
        t_t = rotate(q_base_tool, t_t)
    f_c = o.wrench
    f_c[0], f_c[1], f_c[2] = f_t
    f_c[3], f_c[4], f_c[5] = t_t
    # Low-pass (biquad, direct form II transposed), less the setpoint, deadband, DoF mask.
    for k in range(6):
        x = f_c[k]
        y = p.lowpass_b0 * x + s.lowpass_s1[k]
        s.lowpass_s1[k] = p.lowpass_b1 * x - p.lowpass_a1 * y + s.lowpass_s2[k]
        s.lowpass_s2[k] = p.lowpass_b2 * x - p.lowpass_a2 * y
        y -= p.setpoint[k]
        band = p.deadband_force if k < 3 else p.deadband_torque
        y = y - band if y > band else (y + band if y < -band else 0.0)
        f_c[k] = y * p.dofs[k]
    # The law: reference ⊕ (Ks⁻¹ + Ka T) f, as a step from the last command.
    offset_t, offset_r = _per_axis(p.compliance, f_c)
    advance_t, advance_r = _per_axis(p.accommodation_step, f_c)
    target_p, target_q = _displace(
        vector_of(s.reference_position),
        quat_of(s.reference_quaternion),
        (offset_t[0] + advance_t[0], offset_t[1] + advance_t[1], offset_t[2] + advance_t[2]),
        (offset_r[0] + advance_r[0], offset_r[1] + advance_r[1], offset_r[2] + advance_r[2]),
        base,
    )
    command_p = vector_of(s.command_position)
    command_q = quat_of(s.command_quaternion)
    translation, rotation = _difference(target_p, target_q, command_p, command_q, base)
    # Speed and acceleration caps on the step (translation, rotation).
    translation, flags = _cap(
        translation,
        vector_of(s.translation_step),
        p.max_translation_step,
        p.max_translation_change,
    )
    limits |= flags
    rotation, flags = _cap(
        rotation, vector_of(s.rotation_step), p.max_rotation_step, p.max_rotation_change
    )
    limits |= flags
    new_p, new_q = _displace(command_p, command_q, translation, rotation, base)
    # Workspace box.
    new = o.position
    new[0], new[1], new[2] = new_p
    for k in range(3):
        low, high = p.workspace_low[k], p.workspace_high[k]
        if new[k] < low or new[k] > high:
            new[k] = min(max(new[k], low), high)
            limits |= _WORKSPACE
    new_p = vector_of(new)
    translation, rotation = _difference(new_p, new_q, command_p, command_q, base)
    s.translation_step[0], s.translation_step[1], s.translation_step[2] = translation
    s.rotation_step[0], s.rotation_step[1], s.rotation_step[2] = rotation
    # New reference: the command less the compliant offset.
    minus_t = (-offset_t[0], -offset_t[1], -offset_t[2])
    minus_r = (-offset_r[0], -offset_r[1], -offset_r[2])
    reference_p, reference_q = _displace(new_p, new_q, minus_t, minus_r, base)
    s.reference_position[0], s.reference_position[1], s.reference_position[2] = reference_p
    r = s.reference_quaternion
    r[0], r[1], r[2], r[3] = reference_q
    s.command_position[0], s.command_position[1], s.command_position[2] = new_p
    c = s.command_quaternion
    c[0], c[1], c[2], c[3] = new_q
    o.quaternion[0], o.quaternion[1], o.quaternion[2], o.quaternion[3] = new_q
    return stop | (limits << _LIMIT_SHIFT)
