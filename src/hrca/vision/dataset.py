"""The torch Dataset of the hole detector: hole instances of labelme folders (the synthetic
frames of `hrca.vision.synthesis`, or real images annotated with labelme) as torchvision
detection samples, optionally augmented (`hrca.vision.augmentation`).

Reading a dataset needs neither MuJoCo nor the twin.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from numpy.typing import NDArray

from hrca.errors import FileFormatError
from hrca.vision.augmentation import Augment
from hrca.vision.labelme import read_image, read_labelme


def masks_to_boxes(masks: NDArray) -> NDArray:
    """The bounding boxes of masks.

    Parameters
    ----------
    masks : (N, H, W) bool array
        Non-empty masks.

    Returns
    -------
    (N, 4) float32 array
        [x0, y0, x1, y1] px at pixel edges: x1 = last column + 1 (torchvision's convention
        for boxes from masks).
    """
    boxes = np.zeros((len(masks), 4), dtype=np.float32)
    for k, mask in enumerate(masks):
        v, u = np.nonzero(mask)
        boxes[k] = (u.min(), v.min(), u.max() + 1, v.max() + 1)
    return boxes


def labelme_files(root: str | os.PathLike) -> list[Path]:
    """The labelme files of a folder.

    Parameters
    ----------
    root : str or Path
        A folder of labelme files (e.g. of `hrca.vision.synthesis.synthesize`).

    Returns
    -------
    list of Path
        Every ``*.json`` but ``dataset.json`` and ``*_camera.json``, sorted.

    Raises
    ------
    FileFormatError
        If the folder does not exist or holds none.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileFormatError(f"{root} is not a folder of labelme files")
    files = sorted(
        p
        for p in root.glob("*.json")
        if p.name != "dataset.json" and not p.name.endswith("_camera.json")
    )
    if not files:
        raise FileFormatError(f"{root} holds no labelme files (*.json)")
    return files


class HoleDataset(torch.utils.data.Dataset):
    """Hole instances of labelme folders (synthetic or real) as torchvision detection
    samples.

    Each item is (image (3, H, W) float32 in [0, 1], target) with target ``boxes`` (N, 4)
    float32 [x0, y0, x1, y1] px, ``labels`` (N,) int64 (1 = hole), ``masks`` (N, H, W)
    uint8 and ``hole_index`` (N,) int64 (group_id, −1 where missing, and after
    augmentation).

    Parameters
    ----------
    roots : sequence of str or Path
        Folders of labelme files with their images.
    augment : Augment, optional
        Random changes per sample (None: the images as they are).
    seed : int
        Seed of the augmentation's generator (draws in the order samples are read).

    Raises
    ------
    FileFormatError
        If a folder does not exist or holds no labelme files.
    """

    def __init__(
        self,
        roots: Sequence[str | os.PathLike],
        augment: Augment | None = None,
        seed: int = 0,
    ) -> None:
        self.files = [f for root in roots for f in labelme_files(root)]
        self.augment = augment
        self._rng = np.random.default_rng(seed)

    def __len__(self) -> int:
        return len(self.files)

    def read(self, index: int) -> tuple[NDArray, NDArray, NDArray]:
        """An item without augmentation.

        Parameters
        ----------
        index : int
            Position in `files`.

        Returns
        -------
        image : (H, W, 3) uint8 array
        masks : (N, H, W) bool array
        groups : (N,) int64 array
            Hole indices (group_id, −1 where missing).
        """
        path = self.files[index]
        annotation = read_labelme(path)
        image = read_image(path, annotation)
        instances = annotation.instances()
        masks = np.zeros((len(instances), annotation.height, annotation.width), dtype=bool)
        for k, instance in enumerate(instances):
            masks[k] = instance.mask
        groups = np.array(
            [-1 if i.group_id is None else i.group_id for i in instances], dtype=np.int64
        )
        return image, masks, groups

    def __getitem__(self, index: int) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        image, masks, groups = self.read(index)
        if self.augment is not None:
            image, masks = self.augment.apply(image, masks, self._rng)
            groups = np.full(len(masks), -1, dtype=np.int64)
        target = {
            "boxes": torch.from_numpy(masks_to_boxes(masks)).reshape(-1, 4),
            "labels": torch.ones(len(masks), dtype=torch.int64),
            "masks": torch.from_numpy(masks.astype(np.uint8)),
            "hole_index": torch.from_numpy(groups),
        }
        return torch.from_numpy(image).permute(2, 0, 1).float().div_(255.0), target


def collate(batch: list) -> tuple[list, list]:
    """Batch detection samples as lists (torchvision's detection models take lists).

    Parameters
    ----------
    batch : list of (image, target)
        Items of a `HoleDataset`.

    Returns
    -------
    images : list of torch.Tensor
    targets : list of dict
    """
    images, targets = zip(*batch, strict=True)
    return list(images), list(targets)
