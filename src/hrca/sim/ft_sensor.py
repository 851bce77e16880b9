"""The simulated wrist force/torque sensor: MuJoCo's exact force/torque at the sensor face,
plus a model of a real sensor (modelled on the Mitsubishi 1F-FS001-W200's ratings):
a sample rate, white noise, a bias that starts anywhere and drifts, quantisation and a
measuring range.

Reading convention: the external wrench on everything below the sensor face (gripper, fingers
and bolt), gravity included, in the sensor frame; so at rest it reads the tool's weight, and a
push on the tool reads as that push.
"""

from __future__ import annotations

from collections import deque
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


class SimForceTorqueSensor(ForceTorqueSensor):
    """The sensor between the flange and the gripper of a `SimCell`.

    Parameters
    ----------
    cell : SimCell
        The simulation; the sensor samples after physics steps.
    rng : numpy.random.Generator
        Source of noise, bias and drift.
    model : ForceTorqueModel, optional
        Sensor parameters.
    """

    def __init__(
        self, cell: SimCell, rng: np.random.Generator, model: ForceTorqueModel | None = None
    ) -> None:
        self.cell = cell
        self.rng = rng
        self.model = model or ForceTorqueModel()
        self._period = 1.0 / self.model.rate
        self._bias = np.concatenate(
            (
                rng.normal(0.0, self.model.force_offset, 3),
                rng.normal(0.0, self.model.torque_offset, 3),
            )
        )
        self._tare = np.zeros(6)
        self._samples: deque[tuple[float, np.ndarray, bool]] = deque(maxlen=4096)
        self._next_sample = cell.time
        self._connected = False
        force_adr = cell.model.sensor("ft_force").adr[0]
        torque_adr = cell.model.sensor("ft_torque").adr[0]
        self._force = slice(force_adr, force_adr + 3)
        self._torque = slice(torque_adr, torque_adr + 3)
        cell.on_step(self._on_step)
        self._sample()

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
        if self.cell.time + 1e-9 >= self._next_sample:
            self._sample()

    def _sample(self) -> None:
        m = self.model
        data = self.cell.data
        exact = -np.concatenate((data.sensordata[self._force], data.sensordata[self._torque]))
        drift = np.array([m.force_drift] * 3 + [m.torque_drift] * 3)
        self._bias += self.rng.normal(0.0, 1.0, 6) * drift * np.sqrt(self._period)
        noise = np.array([m.force_noise] * 3 + [m.torque_noise] * 3)
        raw = exact + self._bias + self.rng.normal(0.0, 1.0, 6) * noise
        limits = np.array([m.force_range] * 3 + [m.torque_range] * 3)
        saturated = bool(np.any(np.abs(raw) >= limits))
        raw = np.clip(raw, -limits, limits)
        raw[:3] = _quantise(raw[:3], m.force_resolution)
        raw[3:] = _quantise(raw[3:], m.torque_resolution)
        self._samples.append((self.cell.time, raw, saturated))
        self._next_sample = max(
            self._next_sample + self._period, self.cell.time + 0.5 * self._period
        )

    def read(self) -> Wrench:
        """The latest sample, less the tare bias.

        Raises
        ------
        DeviceError
            If the sensor is not connected.
        """
        if not self._connected:
            raise DeviceError("the F/T sensor is not connected; call connect() first")
        time, raw, saturated = self._samples[-1]
        value = raw - self._tare
        return Wrench(time, value[:3], value[3:], saturated)

    def tare(self, n_samples: int = 50) -> Wrench:
        """Take the mean of the last `n_samples` samples as the new zero.

        Returns
        -------
        Wrench
            The new zero (the bias taken off every reading), sensor frame.

        Raises
        ------
        InvalidInputError
            If `n_samples` is not between 1 and the number of samples taken so far.
        """
        if not 1 <= n_samples <= len(self._samples):
            raise InvalidInputError(
                f"tare needs 1 to {len(self._samples)} samples (those taken so far), "
                f"got {n_samples}"
            )
        recent = np.array([raw for _, raw, _ in list(self._samples)[-n_samples:]])
        self._tare = recent.mean(axis=0)
        return Wrench(self._samples[-1][0], self._tare[:3].copy(), self._tare[3:].copy())
