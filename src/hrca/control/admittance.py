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
readings. The numeric core is one compiled
function, so a step costs microseconds.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.signal import butter

from hrca.errors import InvalidInputError
from hrca.geometry import Pose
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


@dataclass(frozen=True)
class SafetyLimits:
    """Limits enforced by the controller (defence in depth, never a replacement for the
    robot's own safety functions).

    speed [m/s]: tool speed cap (ISO 10218 reduced speed 0.25 m/s); angular_speed [rad/s];
    acceleration [m/s²] and angular_acceleration [rad/s²]: caps on the change of the
    commanded velocity; workspace: (2, 3) box [m] in the base frame, lower and upper corner;
    force_limit [N]: a compensated force beyond it stops the robot (ISO/TS 15066 quasi-static
    limit for the hand: 140 N); torque_limit [N·m]; max_age [s]: a reading older than this
    stops the robot.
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

    stiffness (6,): Ks [N/m ×3, N·m/rad ×3]; accommodation (6,): Ka [m/(N·s) ×3,
    rad/(N·m·s) ×3]; dofs (6,) bool: which of x, y, z, rx, ry, rz follow the push; frame:
    control frame; cutoff_hz: low-pass cut-off [Hz] (None: no filter); deadband (2,):
    force [N] and torque [N·m] below which the push counts as none; bias_blend [s]: time
    constant with which a new tare blends in; setpoint (6,): the wrench [N, N·m] on the tool,
    control frame, that the controller regulates to (force control: an axis moves until the
    surroundings push back with it; e.g. +5 N on z holds a pen on a board below with 5 N),
    zero on the hand-guided axes.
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
    """What one step decided: the command (base frame), the conditioned wrench in the
    control frame (6,), why it stopped (`Stop`) and which limits it met (`Limit`)."""

    command: Pose
    wrench: NDArray
    stop: Stop
    limits: Limit


@dataclass
class ToolLoad:
    """The tool below the sensor: mass [kg] and centre of mass (3,) [m] in the sensor frame."""

    mass: float = 0.0
    centre_of_mass: NDArray = field(default_factory=lambda: np.zeros(3))


GRAVITY = np.array([0.0, 0.0, -9.81])


class AdmittanceController:
    """The KTC for one robot and sensor.

    Parameters
    ----------
    gains : KTCGains
    limits : SafetyLimits
    period : float
        Control period T [s] (the robot's).
    T_tool_sensor : Pose
        The sensor frame in the tool frame.
    load : ToolLoad
        The tool's weight to compensate.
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
        self.load = load or ToolLoad()
        nyquist = 0.5 / self.period
        if gains.cutoff_hz is None:
            b, a = np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0])
        elif gains.cutoff_hz >= nyquist:
            raise InvalidInputError(
                f"cutoff_hz must be below the control rate's Nyquist frequency {nyquist:.1f} Hz"
            )
        else:
            b, a = butter(2, gains.cutoff_hz, fs=1.0 / self.period)
        self._params = np.concatenate(
            (
                1.0 / np.asarray(gains.stiffness, float),  # 0:6 compliance
                np.asarray(gains.accommodation, float) * self.period,  # 6:12
                np.asarray(gains.dofs, float),  # 12:18
                b,  # 18:21
                a[1:],  # 21:23
                gains.deadband,  # 23:25
                [
                    limits.speed * self.period,  # 25
                    limits.angular_speed * self.period,  # 26
                    limits.acceleration * self.period**2,  # 27
                    limits.angular_acceleration * self.period**2,  # 28
                    limits.force_limit,  # 29
                    limits.torque_limit,  # 30
                    float(gains.frame),  # 31
                    self.period / gains.bias_blend,  # 32: blend per step
                ],
                np.ravel(limits.workspace),  # 33:39
                T_tool_sensor.position,  # 39:42
                T_tool_sensor.quaternion,  # 42:46
                GRAVITY,  # 46:49
                [limits.max_age],  # 49
                np.asarray(gains.setpoint, float),  # 50:56
            )
        )
        # State: 0:7 reference pose (x, y, z, qw, qx, qy, qz); 7:14 last command; 14:20 last
        # command step (velocity × T); 20:26 bias; 26:32 bias target; 32:44 low-pass state
        # (direct form II transposed, two values per channel).
        self._state = np.zeros(44)
        self._stopped = Stop.NONE
        self._load = np.concatenate(([self.load.mass], self.load.centre_of_mass))

    def reset(self, T_base_tool: Pose) -> None:
        """Start from the measured pose, at rest, with no push, and clear any stop; the tare
        is kept (fully blended in)."""
        pose = T_base_tool.as_array()
        bias = self._state[26:32].copy()
        self._state[:] = 0.0
        self._state[0:7] = pose
        self._state[7:14] = pose
        self._state[20:26] = bias
        self._state[26:32] = bias
        self._stopped = Stop.NONE

    @property
    def stopped(self) -> Stop:
        """Why the controller is stopped (latched until `reset`), or Stop.NONE."""
        return self._stopped

    def set_load(self, load: ToolLoad) -> None:
        """Compensate another tool weight from now on."""
        self.load = load
        self._load = np.concatenate(([load.mass], load.centre_of_mass))

    def tare(self, wrench_raw: NDArray, T_base_tool: Pose) -> None:
        """Zero the push on this reading (6,) [sensor frame], taken with no one touching the
        tool at `T_base_tool`: the bias is what is left after the tool's weight; it blends in
        over `gains.bias_blend`, so taring while pushed does not jump the robot."""
        wrench_raw = finite_array("wrench_raw", wrench_raw, (6,))
        gravity = tool_weight(self._load, T_base_tool.quaternion, self.T_tool_sensor.quaternion)
        self._state[26:32] = wrench_raw - gravity

    def step(self, T_base_tool: Pose, wrench_raw: NDArray, age: float, saturated: bool) -> KTCStep:
        """One control cycle: measured tool pose, raw sensor wrench (6,) [N, N·m, sensor frame]
        and its age [s] → the next command. Once stopped, it holds the last command."""
        pose = np.concatenate((T_base_tool.position, T_base_tool.quaternion))
        wrench = np.asarray(wrench_raw, dtype=np.float64)
        if wrench.shape != (6,):
            raise InvalidInputError(f"wrench_raw must have shape (6,), got {wrench.shape}")
        out = np.empty(13)
        code = _ktc_step(
            self._state,
            self._params,
            self._load,
            pose,
            wrench,
            float(age),
            bool(saturated),
            int(self._stopped),
            out,
        )
        if code:
            self._stopped |= Stop(code & 0xFF)
            limits = Limit(code >> 8)
        else:
            limits = Limit.NONE
        return KTCStep(Pose.trusted(out[0:3], out[3:7]), out[7:13], self._stopped, limits)


def tool_weight(load: NDArray, q_base_tool: NDArray, q_tool_sensor: NDArray) -> NDArray:
    """The tool's weight as the sensor reads it (6,) [N, N·m, sensor frame]: load = (mass
    [kg], centre of mass (3,) [m] in the sensor frame)."""
    out = np.empty(6)
    _gravity_wrench(load, q_base_tool, q_tool_sensor, GRAVITY, out)
    return out


@njit(cache=True, inline="always")
def _qmul(a, b, out):
    w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    out[0], out[1], out[2], out[3] = w, x, y, z


@njit(cache=True, inline="always")
def _rotate(q, v, out, inverse):
    """out = R(q) v, or R(q)ᵀ v if inverse."""
    s = -1.0 if inverse else 1.0
    w, x, y, z = q[0], s * q[1], s * q[2], s * q[3]
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    out[0] = v[0] + w * tx + (y * tz - z * ty)
    out[1] = v[1] + w * ty + (z * tx - x * tz)
    out[2] = v[2] + w * tz + (x * ty - y * tx)


@njit(cache=True, inline="always")
def _exp(v, out):
    """Unit quaternion of the rotation vector v (rotation by |v| about v)."""
    angle = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    half = 0.5 * angle
    scale = 0.5 - angle * angle / 48.0 if angle < 1e-6 else np.sin(half) / angle
    out[0] = np.cos(half)
    out[1], out[2], out[3] = scale * v[0], scale * v[1], scale * v[2]


@njit(cache=True)
def _gravity_wrench(load, q_base_tool, q_tool_sensor, gravity, out):
    """Weight (6,) of the tool in the sensor frame: force m Rᵀ g, torque c × force."""
    q_base_sensor = np.empty(4)
    _qmul(q_base_tool, q_tool_sensor, q_base_sensor)
    weight = np.empty(3)
    g = np.array([load[0] * gravity[0], load[0] * gravity[1], load[0] * gravity[2]])
    _rotate(q_base_sensor, g, weight, True)
    out[0], out[1], out[2] = weight[0], weight[1], weight[2]
    c = load[1:4]
    out[3] = c[1] * weight[2] - c[2] * weight[1]
    out[4] = c[2] * weight[0] - c[0] * weight[2]
    out[5] = c[0] * weight[1] - c[1] * weight[0]


@njit(cache=True)
def _log(q, out):
    """Rotation vector (3,) of the unit quaternion q, shortest rotation."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    norm = np.sqrt(x * x + y * y + z * z)
    scale = 2.0 / w if norm < 1e-12 else 2.0 * np.arctan2(norm, w) / norm
    out[0], out[1], out[2] = scale * x, scale * y, scale * z


@njit(cache=True)
def _displace(pose, a, b, base, out):
    """out = pose ⊕ (a + b): displacement (3) and rotation vector (3) in the control frame."""
    d = np.empty(3)
    r = np.empty(3)
    for k in range(3):
        d[k] = a[k] + b[k]
        r[k] = a[3 + k] + b[3 + k]
    turn = np.empty(4)
    _exp(r, turn)
    q = np.empty(4)
    if base:
        for k in range(3):
            out[k] = pose[k] + d[k]
        _qmul(turn, pose[3:7], q)
    else:
        moved = np.empty(3)
        _rotate(pose[3:7], d, moved, False)
        for k in range(3):
            out[k] = pose[k] + moved[k]
        _qmul(pose[3:7], turn, q)
    norm = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for k in range(4):
        out[3 + k] = q[k] / norm


@njit(cache=True)
def _difference(a, b, base, out):
    """out = a ⊖ b (6): the displacement and rotation vector, in the control frame at b,
    that take pose b to pose a."""
    d = np.empty(3)
    for k in range(3):
        d[k] = a[k] - b[k]
    inverse = np.array([b[3], -b[4], -b[5], -b[6]])
    q = np.empty(4)
    r = np.empty(3)
    if base:
        out[0], out[1], out[2] = d[0], d[1], d[2]
        _qmul(a[3:7], inverse, q)
    else:
        _rotate(b[3:7], d, r, True)
        out[0], out[1], out[2] = r[0], r[1], r[2]
        _qmul(inverse, a[3:7], q)
    _log(q, r)
    out[3], out[4], out[5] = r[0], r[1], r[2]


@njit(cache=True)
def _cap(step, previous, most, change, start):
    """Limit the change of step[start:start+3] from the previous step to `change`, then its
    length to `most`; returns Limit.ACCELERATION | Limit.SPEED as they applied."""
    flags = 0
    dx = step[start] - previous[start]
    dy = step[start + 1] - previous[start + 1]
    dz = step[start + 2] - previous[start + 2]
    jump = np.sqrt(dx * dx + dy * dy + dz * dz)
    if jump > change:
        scale = change / jump
        step[start] = previous[start] + dx * scale
        step[start + 1] = previous[start + 1] + dy * scale
        step[start + 2] = previous[start + 2] + dz * scale
        flags |= 2
    length = np.sqrt(step[start] ** 2 + step[start + 1] ** 2 + step[start + 2] ** 2)
    if length > most:
        scale = most / length
        step[start] *= scale
        step[start + 1] *= scale
        step[start + 2] *= scale
        flags |= 1
    return flags


@njit(cache=True)
def _ktc_step(state, p, load, pose, wrench, age, saturated, stopped, out):
    """The KTC's numeric core (see the module docstring); returns stop | limits << 8 and
    writes out = [command position (3), quaternion (4), conditioned wrench (6)]."""
    stop = 0
    limits = 0
    for k in range(6):
        if not np.isfinite(wrench[k]):
            stop |= 1
    for k in range(7):
        if not np.isfinite(pose[k]):
            stop |= 1
    if stop == 0 and age > p[49]:
        stop |= 2
    if stop == 0 and saturated:
        stop |= 4
    command = state[7:14]
    if stop != 0 or stopped != 0:
        out[0:7] = command
        out[7:13] = 0.0
        return stop
    # The bias approaches its target with time constant bias_blend.
    blend = min(p[32], 1.0)
    for k in range(6):
        state[20 + k] += blend * (state[26 + k] - state[20 + k])
    # Raw − bias − tool weight, in the sensor frame.
    q_tool_sensor = p[42:46]
    gravity = np.empty(6)
    _gravity_wrench(load, pose[3:7], q_tool_sensor, p[46:49], gravity)
    f_s = np.empty(3)
    t_s = np.empty(3)
    for k in range(3):
        f_s[k] = wrench[k] - state[20 + k] - gravity[k]
        t_s[k] = wrench[3 + k] - state[23 + k] - gravity[3 + k]
    # Force limit on the compensated wrench.
    force = np.sqrt(f_s[0] ** 2 + f_s[1] ** 2 + f_s[2] ** 2)
    torque = np.sqrt(t_s[0] ** 2 + t_s[1] ** 2 + t_s[2] ** 2)
    if force > p[29] or torque > p[30]:
        out[0:7] = command
        out[7:13] = 0.0
        return 8
    # Sensor frame → control frame (origin at the TCP): tool axes, then base axes if asked.
    f_t = np.empty(3)
    t_t = np.empty(3)
    _rotate(q_tool_sensor, f_s, f_t, False)
    _rotate(q_tool_sensor, t_s, t_t, False)
    r = p[39:42]  # sensor origin in the tool frame
    t_t[0] += r[1] * f_t[2] - r[2] * f_t[1]
    t_t[1] += r[2] * f_t[0] - r[0] * f_t[2]
    t_t[2] += r[0] * f_t[1] - r[1] * f_t[0]
    f_c = np.empty(6)
    base = p[31] > 0.5
    if base:
        tmp = np.empty(3)
        _rotate(pose[3:7], f_t, tmp, False)
        f_c[0:3] = tmp
        _rotate(pose[3:7], t_t, tmp, False)
        f_c[3:6] = tmp
    else:
        f_c[0:3] = f_t
        f_c[3:6] = t_t
    # Low-pass (biquad, direct form II transposed), less the setpoint, deadband, DoF mask.
    b0, b1, b2, a1, a2 = p[18], p[19], p[20], p[21], p[22]
    for k in range(6):
        x = f_c[k]
        y = b0 * x + state[32 + 2 * k]
        state[32 + 2 * k] = b1 * x - a1 * y + state[33 + 2 * k]
        state[33 + 2 * k] = b2 * x - a2 * y
        y -= p[50 + k]
        band = p[23] if k < 3 else p[24]
        y = y - band if y > band else (y + band if y < -band else 0.0)
        f_c[k] = y * p[12 + k]
    # The law: reference ⊕ (Ks⁻¹ + Ka T) f, as a step from the last command.
    offset = np.empty(6)
    advance = np.empty(6)
    for k in range(6):
        offset[k] = p[k] * f_c[k]
        advance[k] = p[6 + k] * f_c[k]
    target = np.empty(7)
    _displace(state[0:7], offset, advance, base, target)
    step = np.empty(6)
    _difference(target, command, base, step)
    # Speed and acceleration caps on the step (translation, rotation).
    limits |= _cap(step, state[14:20], p[25], p[27], 0)
    limits |= _cap(step, state[14:20], p[26], p[28], 3)
    new = np.empty(7)
    _displace(command, step, np.zeros(6), base, new)
    # Workspace box.
    for k in range(3):
        low, high = p[33 + k], p[36 + k]
        if new[k] < low or new[k] > high:
            new[k] = min(max(new[k], low), high)
            limits |= 4
    _difference(new, command, base, step)
    state[14:20] = step
    # New reference: the command less the compliant offset.
    minus = np.empty(6)
    for k in range(6):
        minus[k] = -offset[k]
    _displace(new, minus, np.zeros(6), base, state[0:7])
    state[7:14] = new
    out[0:7] = new
    out[7:13] = f_c
    return stop | (limits << 8)
