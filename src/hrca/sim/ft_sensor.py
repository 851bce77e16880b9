"""The simulated wrist force/torque sensor: MuJoCo's exact force/torque at the sensor face,
plus a model of a real sensor (modelled on the Mitsubishi 1F-FS001-W200's ratings):
a sample rate, white noise, a bias that starts anywhere and drifts, quantisation and a
measuring range.

Reading convention: the external wrench on everything below the sensor face (gripper, fingers
and bolt), gravity included, in the sensor frame; so at rest it reads the tool's weight, and a
push on the tool reads as that push.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hrca.devices import ForceTorqueSensor, Wrench
from hrca.errors import DeviceError, InvalidInputError
from hrca.geometry import Pose
from hrca.sim.cell import SimCell


@dataclass(frozen=True)
class ForceTorqueModel:
    """Parameters of the sensor model.

    Parameters
    ----------
    rate : float
        Samples per second [Hz].
    force_noise, torque_noise : float
        Standard deviation of the white noise of each axis [N], [N·m].
    force_offset, torque_offset : float
        Standard deviation of the bias at power-on [N], [N·m].
    force_drift, torque_drift : float
        Random-walk drift of the bias [N/√s], [N·m/√s].
    force_resolution, torque_resolution : float
        Quantisation step [N], [N·m].
    force_range, torque_range : float
        Measuring range of each axis [N], [N·m]; readings are clipped there and flagged.
    """

    rate: float = 1000.0
    force_noise: float = 0.05
    torque_noise: float = 0.002
    force_offset: float = 2.0
    torque_offset: float = 0.05
    force_drift: float = 0.02
    torque_drift: float = 0.0005
    force_resolution: float = 0.02
    torque_resolution: float = 0.0005
    force_range: float = 200.0
    torque_range: float = 4.0

    @classmethod
    def ideal(cls) -> ForceTorqueModel:
        """No noise, bias, drift or quantisation (the exact wrench), 1 kHz."""
        return cls(1000.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, np.inf, np.inf)


def _quantise(values: np.ndarray, step: float) -> np.ndarray:
    return values if step <= 0.0 else np.round(values / step) * step


#: Samples kept for `tare` (the newest last).
HISTORY = 4096
#: Physics steps whose exact wrench waits, at most, for the sensor model (`_flush`).
_PENDING = 256


class SimForceTorqueSensor(ForceTorqueSensor):
    """The sensor between the flange and the gripper of a `SimCell`.

    After every physics step that is due a sample it keeps MuJoCo's exact wrench and the
    time; the model (bias drift, noise, range, quantisation) is applied to the kept samples
    in blocks, when a reading is asked for (`read`, `tare`) or `_PENDING` samples wait:
    sample by sample the same arithmetic in the same order, and the same draws of `rng` in
    the same order (drift, then noise, 6 each per sample), so the readings are those of
    modelling each sample as it comes.

    Parameters
    ----------
    cell : SimCell
        The simulation; the sensor samples after physics steps.
    rng : numpy.random.Generator
        Source of noise, bias and drift (the sensor's own: it draws in blocks).
    model : ForceTorqueModel, optional
        Sensor parameters.
    """

    def __init__(
        self, cell: SimCell, rng: np.random.Generator, model: ForceTorqueModel | None = None
    ) -> None:
        self.cell = cell
        self.rng = rng
        self.model = model or ForceTorqueModel()
        m = self.model
        self._period = 1.0 / m.rate
        self._bias = np.concatenate(
            (rng.normal(0.0, m.force_offset, 3), rng.normal(0.0, m.torque_offset, 3))
        )
        self._drift = np.array([m.force_drift] * 3 + [m.torque_drift] * 3)
        self._sqrt_period = np.sqrt(self._period)
        self._noise = np.array([m.force_noise] * 3 + [m.torque_noise] * 3)
        self._limits = np.array([m.force_range] * 3 + [m.torque_range] * 3)
        self._tare = np.zeros(6)
        # The modelled samples: a ring of HISTORY, `_count` taken in all.
        self._times = np.zeros(HISTORY)
        self._raw = np.zeros((HISTORY, 6))
        self._saturated = np.zeros(HISTORY, dtype=bool)
        self._count = 0
        # The exact wrenches (MuJoCo's sign) still to be modelled, and their times.
        self._pending_times = np.zeros(_PENDING)
        self._pending_exact = np.zeros((_PENDING, 6))
        self._pending = 0
        self._next_sample = cell.time
        self._connected = False
        force_adr = cell.model.sensor("ft_force").adr[0]
        torque_adr = cell.model.sensor("ft_torque").adr[0]
        self._index = np.r_[force_adr : force_adr + 3, torque_adr : torque_adr + 3]
        self._sensordata = cell.data.sensordata
        self._data = cell.data
        cell.on_step(self._on_step)
        self._sample(cell.time)

    @property
    def rate(self) -> float:
        """Sample rate [Hz]."""
        return self.model.rate

    @property
    def T_tool_sensor(self) -> Pose:
        """Pose of the sensor face in the tool (TCP) frame."""
        return self.cell.tool_pose().inverse() @ self.cell.T_base_sensor()

    def connect(self) -> None:
        """Start delivering readings."""
        self._connected = True

    def close(self) -> None:
        """Stop delivering readings."""
        self._connected = False

    def _on_step(self) -> None:
        time = float(self._data.time)
        if time + 1e-9 >= self._next_sample:
            self._sample(time)

    def _sample(self, time: float) -> None:
        """Keep the exact wrench of now (simulated `time` [s]) for the model."""
        if self._pending == _PENDING:
            self._flush()
        k = self._pending
        self._pending_times[k] = time
        self._pending_exact[k] = self._sensordata[self._index]
        self._pending = k + 1
        self._next_sample = max(self._next_sample + self._period, time + 0.5 * self._period)

    def _flush(self) -> None:
        """Model the waiting samples (drift, noise, range, quantisation)
        into the ring of samples (the class docstring)."""
        n = self._pending
        if n == 0:
            return
        self._pending = 0
        m = self.model
        draws = self.rng.normal(0.0, 1.0, (n, 12))  # per sample: 6 of drift, then 6 of noise
        steps = draws[:, :6] * self._drift * self._sqrt_period
        biases = np.cumsum(np.vstack((self._bias, steps)), axis=0)[1:]
        self._bias = biases[-1].copy()
        raw = -self._pending_exact[:n] + biases + draws[:, 6:] * self._noise
        saturated = np.any(np.abs(raw) >= self._limits, axis=1)
        raw = np.clip(raw, -self._limits, self._limits)
        raw[:, :3] = _quantise(raw[:, :3], m.force_resolution)
        raw[:, 3:] = _quantise(raw[:, 3:], m.torque_resolution)
        slots = (self._count + np.arange(n)) % HISTORY
        self._times[slots] = self._pending_times[:n]
        self._raw[slots] = raw
        self._saturated[slots] = saturated
        self._count += n

    def read(self) -> Wrench:
        """The latest sample, less the tare bias.

        Raises
        ------
        DeviceError
            If the sensor is not connected.
        """
        if not self._connected:
            raise DeviceError("the F/T sensor is not connected; call connect() first")
        self._flush()
        last = (self._count - 1) % HISTORY
        value = self._raw[last] - self._tare
        return Wrench(
            float(self._times[last]), value[:3], value[3:], bool(self._saturated[last])
        )

    def tare(self, n_samples: int = 50) -> Wrench:
        """Take the mean of the last `n_samples` samples as the new zero.

        Returns
        -------
        Wrench
            The new zero (the bias taken off every reading), sensor frame.

        Raises
        ------
        InvalidInputError
            If `n_samples` is not between 1 and the number of samples taken so far (at most
            HISTORY are kept).
        """
        self._flush()
        kept = min(self._count, HISTORY)
        if not 1 <= n_samples <= kept:
            raise InvalidInputError(
                f"tare needs 1 to {kept} samples (those taken so far), got {n_samples}"
            )
        slots = (self._count - n_samples + np.arange(n_samples)) % HISTORY
        self._tare = self._raw[slots].mean(axis=0)
        last = (self._count - 1) % HISTORY
        return Wrench(float(self._times[last]), self._tare[:3].copy(), self._tare[3:].copy())
