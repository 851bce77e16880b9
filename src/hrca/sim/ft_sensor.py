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
from numpy.typing import NDArray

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
    return values if step <= 0.0 else np.rint(values / step) * step  # as np.round


#: Samples kept for `tare` (the newest last).
HISTORY = 4096
#: Samples whose random draws are made at once (`_draw`).
_BLOCK = 1024
#: Ring of the samples kept and those drawn for ahead.
_RING = HISTORY + _BLOCK


class SimForceTorqueSensor(ForceTorqueSensor):
    """The sensor between the flange and the gripper of a `SimCell`.

    After every physics step that is due a sample it keeps MuJoCo's exact wrench and the
    time; the model is applied when a reading is asked for (`read`, `tare`), to the samples
    read. The bias's random walk and the noise do not depend on the wrench: they are drawn
    for `_BLOCK` samples at a time, with the same draws of `rng` in the same order as one
    sample at a time (per sample 6 of drift, then 6 of noise) and the same arithmetic, so
    every reading is the one of modelling each sample as it comes.

    Parameters
    ----------
    cell : SimCell
        The simulation; the sensor samples after physics steps.
    rng : numpy.random.Generator
        Source of noise, bias and drift (the sensor's own: it draws ahead).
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
        self._low = -self._limits
        # Both quantised: one step per axis (else `_quantise` per part, which skips a 0).
        self._resolution = (
            np.array([m.force_resolution] * 3 + [m.torque_resolution] * 3)
            if m.force_resolution > 0.0 and m.torque_resolution > 0.0
            else None
        )
        self._tare = np.zeros(6)
        # Sample k (of `_count` taken) in slot k % _RING: its time, the exact wrench with
        # MuJoCo's sign, and the bias and noise drawn for it (`_drawn` samples so far).
        self._times = np.zeros(_RING)
        self._exact = np.zeros((_RING, 6))
        self._biases = np.zeros((_RING, 6))
        self._noises = np.zeros((_RING, 6))
        self._count = 0
        self._drawn = 0
        self._next_sample = cell.time
        self._connected = False
        force_adr = cell.model.sensor("ft_force").adr[0]
        torque_adr = cell.model.sensor("ft_torque").adr[0]
        self._index: slice | NDArray = (
            slice(force_adr, force_adr + 6)  # MuJoCo puts them one after the other
            if torque_adr == force_adr + 3
            else np.r_[force_adr : force_adr + 3, torque_adr : torque_adr + 3]
        )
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
        """Keep the exact wrench of now (simulated `time` [s])."""
        if self._count == self._drawn:
            self._draw()
        slot = self._count % _RING
        self._times[slot] = time
        self._exact[slot] = self._sensordata[self._index]
        self._count += 1
        self._next_sample = max(self._next_sample + self._period, time + 0.5 * self._period)

    def _draw(self) -> None:
        """The bias (its random walk on from the last) and the noise of the next _BLOCK
        samples."""
        draws = self.rng.normal(0.0, 1.0, (_BLOCK, 12))  # per sample: 6 of drift, 6 of noise
        steps = draws[:, :6] * self._drift * self._sqrt_period
        biases = np.cumsum(np.vstack((self._bias, steps)), axis=0)[1:]
        self._bias = biases[-1].copy()
        slots = (self._drawn + np.arange(_BLOCK)) % _RING
        self._biases[slots] = biases
        self._noises[slots] = draws[:, 6:] * self._noise
        self._drawn += _BLOCK

    def _model(self, slots: NDArray | slice) -> tuple[NDArray, NDArray]:
        """The readings (k, 6) of the samples in `slots` (exact + bias + noise, clipped to
        the range and quantised) and whether each was saturated (k,)."""
        raw = -self._exact[slots] + self._biases[slots] + self._noises[slots]
        saturated = (np.abs(raw) >= self._limits).any(axis=1)
        raw = np.minimum(np.maximum(raw, self._low), self._limits)  # np.clip, sooner
        if self._resolution is not None:
            raw = np.rint(raw / self._resolution) * self._resolution  # `_quantise`, per axis
        else:
            m = self.model
            raw[:, :3] = _quantise(raw[:, :3], m.force_resolution)
            raw[:, 3:] = _quantise(raw[:, 3:], m.torque_resolution)
        return raw, saturated

    def read(self) -> Wrench:
        """The latest sample, less the tare bias.

        Raises
        ------
        DeviceError
            If the sensor is not connected.
        """
        if not self._connected:
            raise DeviceError("the F/T sensor is not connected; call connect() first")
        last = (self._count - 1) % _RING
        raw, saturated = self._model(slice(last, last + 1))
        value = raw[0] - self._tare
        return Wrench(float(self._times[last]), value[:3], value[3:], bool(saturated[0]))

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
        kept = min(self._count, HISTORY)
        if not 1 <= n_samples <= kept:
            raise InvalidInputError(
                f"tare needs 1 to {kept} samples (those taken so far), got {n_samples}"
            )
        slots = (self._count - n_samples + np.arange(n_samples)) % _RING
        self._tare = self._model(slots)[0].mean(axis=0)
        last = (self._count - 1) % _RING
        return Wrench(float(self._times[last]), self._tare[:3].copy(), self._tare[3:].copy())
