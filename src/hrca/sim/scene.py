"""What is on the table: the bar with its holes, where the stationary gripper holds it, how
the scene looks, and the ground truth of the hole poses. Randomised from a seed.

Frames: base = the robot base on the table top (z up). The bar frame sits at the centre of the
bar's top face, x along the bar, z up. Hole i's frame sits at the centre of its opening on
the top face, z along the hole axis out of the bar.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_exp
from hrca.randomness import Stream, stream


@dataclass(frozen=True)
class BarGeometry:
    """The bar and its through holes on its centre line.

    Parameters
    ----------
    length, width, thickness : float
        The bar's size [m].
    hole_spacing : float
        Distance between neighbouring holes [m].
    bolt_diameter : float
        The bolt's diameter [m].
    clearance : float
        Hole diameter less the bolt's [m].
    n_holes : int
        Number of holes.

    Raises
    ------
    InvalidInputError
        If the clearance is not in (0, bolt_diameter), or the holes do not fit the bar.
    """

    length: float = 0.200
    width: float = 0.030
    thickness: float = 0.010
    hole_spacing: float = 0.060
    bolt_diameter: float = 0.008
    clearance: float = 0.0005
    n_holes: int = 3

    def __post_init__(self) -> None:
        if not 0.0 < self.clearance < self.bolt_diameter:
            raise InvalidInputError(
                f"clearance must be in (0, bolt diameter {self.bolt_diameter} m), "
                f"got {self.clearance}"
            )
        if self.n_holes < 1 or (self.n_holes - 1) * self.hole_spacing + 0.06 > self.length:
            raise InvalidInputError(
                f"{self.n_holes} holes {self.hole_spacing} m apart do not fit a {self.length} m bar"
            )

    @property
    def hole_radius(self) -> float:
        """Radius of each hole [m]."""
        return 0.5 * (self.bolt_diameter + self.clearance)

    def hole_offsets(self) -> np.ndarray:
        """x of each hole centre in the bar frame (n_holes,) [m]."""
        return (np.arange(self.n_holes) - (self.n_holes - 1) / 2) * self.hole_spacing


@dataclass(frozen=True)
class PlacementRanges:
    """Where the worker may put the stationary gripper with the bar.

    Parameters
    ----------
    x, y : tuple of float, (2,)
        Range of its centre on the table, base frame [m].
    yaw_deg : tuple of float, (2,)
        Range of its turn about the vertical [deg].
    slide : tuple of float, (2,)
        Range of how far the bar slides in its jaws, along the bar [m].
    bar_top : float
        Height of the bar's top face above the table (base frame z) [m].
    """

    x: tuple[float, float] = (0.46, 0.54)
    y: tuple[float, float] = (-0.06, 0.06)
    yaw_deg: tuple[float, float] = (-20.0, 20.0)
    slide: tuple[float, float] = (-0.01, 0.01)
    bar_top: float = 0.12


@dataclass(frozen=True)
class Appearance:
    """How the scene looks: the light, and colours.

    Parameters
    ----------
    light_position : tuple of float, (3,)
        The spot light's position, base frame [m].
    light_intensity : float
        Its brightness (diffuse, 0–1).
    ambient : float
        Ambient light of the headlight (0–1).
    bar_rgba : tuple of float, (4,)
        The bar's colour (RGBA, 0–1).
    table_rgb1, table_rgb2 : tuple of float, (3,)
        The two colours of the table's checker texture (RGB, 0–1).
    fixture_rgba : tuple of float, (4,)
        The stationary gripper's colour (RGBA, 0–1).
    """

    light_position: tuple[float, float, float] = (0.5, -0.2, 1.2)
    light_intensity: float = 0.7
    ambient: float = 0.3
    bar_rgba: tuple[float, float, float, float] = (0.70, 0.72, 0.75, 1.0)
    table_rgb1: tuple[float, float, float] = (0.35, 0.32, 0.28)
    table_rgb2: tuple[float, float, float] = (0.30, 0.28, 0.25)
    fixture_rgba: tuple[float, float, float, float] = (0.20, 0.25, 0.45, 1.0)


@dataclass(frozen=True)
class Scene:
    """One placement of the bar: T_base_bar, the target hole and the look of the cell.

    Parameters
    ----------
    seed : int
        The seed it was drawn from.
    T_base_bar : Pose
        The bar frame (centre of its top face, x along it, z up) in the base frame.
    target_hole : int
        Index of the hole to insert into.
    bar : BarGeometry
        The bar.
    appearance : Appearance
        The look of the cell.
    slide : float
        How far the bar sits along its x from the stationary gripper's centre [m].
    """

    seed: int
    T_base_bar: Pose
    target_hole: int
    bar: BarGeometry = field(default_factory=BarGeometry)
    appearance: Appearance = field(default_factory=Appearance)
    slide: float = 0.0

    def hole_poses(self) -> list[Pose]:
        """Ground-truth T_base_hole of every hole (for evaluation, never for the pipeline)."""
        return [self.T_base_bar @ Pose([x, 0.0, 0.0]) for x in self.bar.hole_offsets()]

    def T_base_fixture(self) -> Pose:
        """Pose of the stationary gripper: the bar frame without the bar's slide."""
        return self.T_base_bar @ Pose([-self.slide, 0.0, 0.0])


def sample_scene(
    seed: int,
    ranges: PlacementRanges | None = None,
    bar: BarGeometry | None = None,
    randomize_appearance: bool = True,
) -> Scene:
    """A random placement (and look) of the bar, reproducible from `seed`.

    Parameters
    ----------
    seed : int
        Seed (≥ 0) of the scene's random stream.
    ranges : PlacementRanges, optional
        Where the bar may be put (default: `PlacementRanges()`).
    bar : BarGeometry, optional
        The bar (default: `BarGeometry()`).
    randomize_appearance : bool
        Draw the look too (`random_appearance`); False: `Appearance()`.
    """
    ranges = ranges or PlacementRanges()
    bar = bar or BarGeometry()
    rng = stream(seed, Stream.SCENE)
    yaw = np.radians(rng.uniform(*ranges.yaw_deg))
    slide = rng.uniform(*ranges.slide)
    centre = np.array([rng.uniform(*ranges.x), rng.uniform(*ranges.y), ranges.bar_top])
    rotation = quat_exp([0.0, 0.0, yaw / 2])
    T_base_fixture = Pose(centre, rotation)
    T_base_bar = T_base_fixture @ Pose([slide, 0.0, 0.0])
    target = int(rng.integers(bar.n_holes))
    appearance = random_appearance(rng) if randomize_appearance else Appearance()
    return Scene(seed, T_base_bar, target, bar, appearance, slide)


def random_appearance(rng: np.random.Generator) -> Appearance:
    """Light above the table from a random side, brightness, and random colours."""
    grey = rng.uniform(0.45, 0.85)
    tint = rng.uniform(-0.08, 0.08, 3)
    table = rng.uniform(0.1, 0.6, 3)
    return Appearance(
        light_position=(rng.uniform(0.1, 0.9), rng.uniform(-0.6, 0.4), rng.uniform(0.9, 1.6)),
        light_intensity=rng.uniform(0.45, 0.9),
        ambient=rng.uniform(0.15, 0.4),
        bar_rgba=(*np.clip(grey + tint, 0.2, 0.95), 1.0),
        table_rgb1=tuple(table),
        table_rgb2=tuple(np.clip(table * rng.uniform(0.6, 0.95), 0.0, 1.0)),
        fixture_rgba=(*rng.uniform(0.1, 0.6, 3), 1.0),
    )
