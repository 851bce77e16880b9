"""Export episodes as one robomimic HDF5 dataset (robomimic's "Dataset Structure": a ``data``
group of ``demo_N`` groups, and ``mask`` filter keys), read by robomimic's
``SequenceDataset`` with any HDF5 reader besides.

Each episode is resampled to `fps` (`export_episode.resample`). Quaternions are converted to
robosuite's order (x, y, z, w) here, and only here: hrca's files use (w, x, y, z).

- ``actions`` (N, 7): the commanded tool pose T_base_tool, position [m] in the base frame +
  quaternion (x, y, z, w) — an absolute pose target, not a delta;
- ``states`` (N, 19): measured position [m], quaternion (x, y, z, w), joints [rad],
  compensated wrench [N, N·m] (there is no simulator state to restore: this is the robot's);
- ``obs/robot0_eef_pos`` (N, 3) [m], ``obs/robot0_eef_quat`` (N, 4) (x, y, z, w),
  ``obs/robot0_joint_pos`` (N, 6) [rad], ``obs/ft_wrench`` (N, 6) compensated wrench
  [fx, fy, fz, tx, ty, tz] in the control frame, ``obs/camera_image`` (N, H, W, 3) uint8
  (where the episodes have camera recordings; the latest frame at or before each sample);
- ``next_obs/<key>``: the observation of the next sample (the last sample's is its own);
- ``rewards`` (N,): 1 at the last sample of a successful episode, else 0; ``dones`` (N,): 1
  at the last sample;
- ``mask/train``, ``mask/valid``: the last ⌈`valid_fraction`·N⌉ episodes (at most N − 1, so
  at least one trains) are the validation split, the others train.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Final

import h5py
import numpy as np
from numpy.typing import NDArray

from hrca.episodes.export_episode import (
    ExportEpisode,
    ResampledEpisode,
    check_fps,
    load_episodes,
    resample,
)
from hrca.errors import InvalidInputError
from hrca.files import atomic_write, writable_target
from hrca.validation import float_in, positive_int

#: ``data.attrs["env_args"]["env_name"]``.
ENV_NAME: Final = "hrca_insertion"
OBS_KEYS: Final = ("robot0_eef_pos", "robot0_eef_quat", "robot0_joint_pos", "ft_wrench")
IMAGE_KEY: Final = "camera_image"


def wxyz_to_xyzw(quaternions: NDArray) -> NDArray:
    """(..., 4) quaternions (w, x, y, z) → (x, y, z, w) (robosuite's order)."""
    return np.concatenate((quaternions[..., 1:], quaternions[..., :1]), axis=-1)


def downscale(images: NDArray, factor: int) -> NDArray:
    """(N, H, W, 3) uint8 images averaged over `factor` × `factor` blocks (area resampling);
    rows and columns past the last whole block are dropped."""
    if factor == 1:
        return images
    n, h, w, c = images.shape
    h2, w2 = h // factor, w // factor
    blocks = images[:, : h2 * factor, : w2 * factor].reshape(n, h2, factor, w2, factor, c)
    return np.rint(blocks.mean(axis=(2, 4))).astype(np.uint8)


def split(names: Sequence[str], valid_fraction: float) -> tuple[list[str], list[str]]:
    """(train, valid): the last ⌈valid_fraction·N⌉ names (at most N − 1) are valid."""
    n_valid = min(math.ceil(valid_fraction * len(names) - 1e-9), len(names) - 1)
    n_train = len(names) - n_valid
    return list(names[:n_train]), list(names[n_train:])


def _observations(item: ResampledEpisode, image_downscale: int) -> dict[str, NDArray]:
    obs = {
        "robot0_eef_pos": item.positions,
        "robot0_eef_quat": wxyz_to_xyzw(item.quaternions),
        "robot0_joint_pos": item.joints,
        "ft_wrench": item.wrench_control,
    }
    color = item.color()
    if color is not None:
        obs[IMAGE_KEY] = downscale(color, image_downscale)
    return obs


def export_robomimic(
    episodes: Sequence[ExportEpisode],
    out_file: str | os.PathLike,
    fps: float = 20.0,
    *,
    image_downscale: int = 1,
    valid_fraction: float = 0.1,
    allow_incomplete: bool = False,
    overwrite: bool = False,
) -> Path:
    """Write `episodes` as a robomimic HDF5 dataset at `out_file` (atomically); returns it.

    Parameters
    ----------
    episodes : sequence of ExportEpisode
        ``demo_<index>`` each. Every episode has a camera recording (of one size) or none has.
    out_file : str or os.PathLike
        The ``.hdf5`` file to write.
    fps : float
        The control rate [Hz] the episodes are resampled to (robomimic's samples are
        control steps; robosuite's default control rate is 20 Hz).
    image_downscale : int
        Average the camera images over blocks of this many pixels a side (1: as recorded).
    valid_fraction : float
        Share of the episodes in ``mask/valid`` (in [0, 1)), the last ones.
    allow_incomplete : bool
        Export demonstrations whose writer never closed them; refused by default.
    overwrite : bool
        Replace an existing file.

    Raises
    ------
    InvalidInputError
        Bad arguments or episodes (see `export_episode.load_episodes`), an existing file
        without `overwrite`.
    FileFormatError, FileWriteError
        A file that is not what it should be; the output cannot be written.
    """
    fps = check_fps(fps)
    image_downscale = positive_int("image_downscale", image_downscale)
    valid_fraction = float_in("valid_fraction", valid_fraction, 0.0, 1.0)
    if valid_fraction >= 1.0:
        raise InvalidInputError(f"valid_fraction must be in [0, 1), got {valid_fraction}")
    target = writable_target(out_file)
    if target.exists() and not overwrite:
        raise InvalidInputError(f"{out_file} exists; pass overwrite=True to replace it")
    loaded = load_episodes(episodes, allow_incomplete=allow_incomplete, camera="all-or-none")
    resampled = [resample(item, fps) for item in loaded]
    first = loaded[0].demonstration
    env_args = {
        "env_name": ENV_NAME,
        # No simulator to rebuild (robomimic's EnvType has robosuite = 1, gym = 2, iGibson = 3):
        # null, so robomimic makes no environment from it; train with rollouts disabled.
        "type": None,
        "env_kwargs": {
            "robot": str(first.metadata.get("robot", "")),
            "control_freq": fps,
            "control_delta": False,
            "action": "commanded tool pose T_base_tool: position [m], base frame + "
            "quaternion (x, y, z, w)",
            "frames": {
                "positions": "base",
                "ft_wrench": str(first.metadata.get("control_frame", "tool")),
                "camera_image": "camera (optical frame: x right, y down, z forward)",
            },
            "units": "SI: s, m, rad, N, N·m; images uint8 RGB",
            "quaternion_order": "xyzw",
            "image_downscale": image_downscale,
        },
    }
    names = [f"demo_{item.episode.index}" for item in resampled]
    train, valid = split(names, valid_fraction)
    with atomic_write(out_file) as temporary, h5py.File(temporary, "w") as f:
        data = f.create_group("data")
        total = 0
        for name, item in zip(names, resampled, strict=True):
            n = len(item)
            total += n
            group = data.create_group(name)
            group.attrs["num_samples"] = np.int64(n)
            group.attrs["task"] = item.episode.task
            group.attrs["success"] = (
                "unknown" if item.episode.success is None else str(item.episode.success).lower()
            )
            group.attrs["source"] = str(item.episode.demonstration)
            group.create_dataset(
                "actions",
                data=np.concatenate(
                    (item.commanded_positions, wxyz_to_xyzw(item.commanded_quaternions)), axis=1
                ),
            )
            obs = _observations(item, image_downscale)
            group.create_dataset(
                "states",
                data=np.concatenate(
                    (
                        obs["robot0_eef_pos"],
                        obs["robot0_eef_quat"],
                        item.joints,
                        item.wrench_control,
                    ),
                    axis=1,
                ),
            )
            rewards = np.zeros(n)
            if item.episode.success:
                rewards[-1] = 1.0
            dones = np.zeros(n, dtype=np.int64)
            dones[-1] = 1
            group.create_dataset("rewards", data=rewards)
            group.create_dataset("dones", data=dones)
            for key, values in obs.items():
                following = np.concatenate((values[1:], values[-1:]), axis=0)
                for where, array in (("obs", values), ("next_obs", following)):
                    if key == IMAGE_KEY:
                        group.create_dataset(
                            f"{where}/{key}",
                            data=array,
                            chunks=(1, *array.shape[1:]),
                            compression="gzip",
                            compression_opts=4,
                        )
                    else:
                        group.create_dataset(f"{where}/{key}", data=array)
        data.attrs["total"] = np.int64(total)
        data.attrs["env_args"] = json.dumps(env_args)
        mask = f.create_group("mask")
        for key, members in (("train", train), ("valid", valid)):
            mask.create_dataset(key, data=np.array(members, dtype="S"))
    return Path(out_file)


__all__ = [
    "ENV_NAME",
    "IMAGE_KEY",
    "OBS_KEYS",
    "downscale",
    "export_robomimic",
    "split",
    "wxyz_to_xyzw",
]
