"""What each geom of the cell's model is: the semantic labels of the twin's ground-truth
segmentation ("table", "bar", "hole0", ...), from the geom names of `hrca.sim.model` and,
for the unnamed arm links, their bodies.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.errors import InvalidInputError


@dataclass(frozen=True)
class SemanticLabels:
    """What each geom of the cell is.

    Parameters
    ----------
    names : tuple of str
        Label of each label id: 0 "background" (nothing seen), then "table", "bar" (all of
        the bar but its hole walls), "hole0" … (the ring of boxes that forms each hole's
        wall), "fixture" (the stationary gripper), "peg" (the bolt), "gripper" (F/T sensor,
        gripper and fingers), "arm" (base and links), "other".
    geom_label : (ngeom,) int array
        Label id of each geom id.
    """

    names: tuple[str, ...]
    geom_label: NDArray

    def id(self, name: str) -> int:
        """The label id of a label name.

        Parameters
        ----------
        name : str
            One of `names`.

        Returns
        -------
        int
            Its index in `names`.

        Raises
        ------
        InvalidInputError
            If there is no such label (the message names the labels there are).
        """
        if name not in self.names:
            raise InvalidInputError(f"no label {name!r}; the labels are {list(self.names)}")
        return self.names.index(name)

    def geoms(self, *names: str) -> NDArray:
        """The geoms that carry any of some labels.

        Parameters
        ----------
        *names : str
            Label names.

        Returns
        -------
        (N,) int array
            Their geom ids, ascending.
        """
        return np.flatnonzero(np.isin(self.geom_label, [self.id(n) for n in names]))

    def image(self, segmentation: NDArray) -> NDArray:
        """The label image of a geom-id image.

        Parameters
        ----------
        segmentation : (H, W) int array
            Geom ids, -1 where nothing is seen.

        Returns
        -------
        (H, W) uint8 array
            Label ids (0 = background where nothing is seen).
        """
        lookup = np.concatenate(([0], self.geom_label)).astype(np.uint8)
        return lookup[np.asarray(segmentation) + 1]

    def by_geom(self) -> dict[int, str]:
        """The label of every geom.

        Returns
        -------
        dict
            {geom id: label name}.
        """
        return {g: self.names[k] for g, k in enumerate(self.geom_label.tolist())}


_HOLE = re.compile(r"hole(\d+)_")
_HOLE_WALL = re.compile(r"hole(\d+)_ring\d+")
_ARM_BODY = re.compile(r"base|link\d+")


def semantic_labels(model: mujoco.MjModel) -> SemanticLabels:
    """The labels of the cell's geoms, from their names (see `hrca.sim.model`) and, for the
    unnamed arm links, their bodies.

    Parameters
    ----------
    model : mujoco.MjModel
        The cell's model (`hrca.sim.model`).

    Returns
    -------
    SemanticLabels
    """
    names = [model.geom(g).name for g in range(model.ngeom)]
    holes = sorted({int(m.group(1)) for n in names if (m := _HOLE.match(n))})
    table = ("background", "table", "bar", *(f"hole{i}" for i in holes))
    table += ("fixture", "peg", "gripper", "arm", "other")
    index = {name: k for k, name in enumerate(table)}
    labels = np.empty(model.ngeom, dtype=np.int32)
    for g, name in enumerate(names):
        body = model.body(model.geom_bodyid[g]).name
        if name == "table":
            label = "table"
        elif wall := _HOLE_WALL.fullmatch(name):
            label = f"hole{int(wall.group(1))}"
        elif name.startswith("bar_block") or _HOLE.match(name):
            label = "bar"
        elif name.startswith("fixture_"):
            label = "fixture"
        elif name in ("peg", "peg_tip", "peg_collar"):
            label = "peg"
        elif name in ("gripper", "ft_sensor") or name.startswith("finger_"):
            label = "gripper"
        elif _ARM_BODY.fullmatch(body):
            label = "arm"
        else:
            label = "other"
        labels[g] = index[label]
    labels.setflags(write=False)
    return SemanticLabels(table, labels)
