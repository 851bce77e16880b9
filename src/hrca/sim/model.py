"""The MJCF model of the whole cell: table, arm with tool, stationary gripper with the bar,
RGB-D camera, lights, and the target frame of the Cartesian spring. Built as text from a
`Scene`, so every placement and look is its own model.

Contact settings follow what keeps a pushed peg stable here (DESIGN.md, simulation facts):
1 ms steps, implicitfast, Newton, elliptic cones, solref 0.004 1, solimp 0.95 0.99 0.001.
Each hole is a ring of 24 boxes; the bolt has a chamfered tip; the bolt is a free body that
the gripper holds by a stiff weld (an equality constraint, since friction grasps creep) and
lets go of by turning the weld off (`hrca.sim.gripper`).

Off by default, a flat calibration plate (`BoardPlate`) can stand in the cell for camera
calibration: a textured, visual-only rectangle whose image `paint_board` writes into the
compiled model before a renderer is made (MuJoCo uploads textures when it creates one).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.sim.arm import (
    ToolGeometry,
    actuators_xml,
    arm_xml,
    bolt_xml,
    chamfered_peg_tip,
    grip_weld_xml,
)
from hrca.sim.scene import BarGeometry, Scene

TIMESTEP = 0.001
#: The camera: 640 × 480, fx = fy = 615 px (a RealSense D435 colour stream), on a stand in
#: front of the fixture looking down at the bar.
IMAGE_WIDTH, IMAGE_HEIGHT, FOCAL_PX = 640, 480, 615.0
CAMERA_POSITION = np.array([0.50, -0.26, 0.46])
CAMERA_TARGET = np.array([0.50, 0.0, 0.12])
#: Ring of boxes forming each hole: number, radial thickness [m].
RING_BOXES, RING_THICKNESS = 24, 0.003

CONTACT = 'solref="0.004 1" solimp="0.95 0.99 0.001"'
#: A whiteboard on its stand gives more than the bar (and a marker glides on it): a 5× slower
#: contact time constant, and its own friction (priority over the bolt's).
BOARD_CONTACT = 'solref="0.02 1" solimp="0.9 0.95 0.002" priority="1" friction="0.2 0.005 0.0001"'


def _vector(values) -> str:
    return " ".join(f"{float(v):.10g}" for v in values)


def _box(name: str, centre, half, yaw: float = 0.0, cls: str = "bar") -> str:
    quat = _vector([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    return (
        f'<geom name="{name}" class="{cls}" type="box" pos="{_vector(centre)}" '
        f'size="{_vector(half)}" quat="{quat}"/>'
    )


def hole_geoms(index: int, x: float, bar: BarGeometry) -> list[str]:
    """The square block of bar around hole `index` at x [m] (bar frame): a ring of boxes
    whose inner faces bound the hole, and boxes filling the rest of the block."""
    r, t, z = bar.hole_radius, RING_THICKNESS, -bar.thickness / 2
    half_thickness = bar.thickness / 2
    geoms = []
    tangential = (r + t) * np.tan(np.pi / RING_BOXES)
    for k in range(RING_BOXES):
        angle = 2 * np.pi * k / RING_BOXES
        centre = (x + (r + t / 2) * np.cos(angle), (r + t / 2) * np.sin(angle), z)
        half = (t / 2, tangential, half_thickness)
        geoms.append(_box(f"hole{index}_ring{k}", centre, half, angle))
    # Fill the square block [x ± w/2] × [± w/2] outside the ring: slices in y, whose inner
    # ends stay inside the ring's outer polygon (inscribed radius `inner`), then strips.
    a = bar.width / 2
    inner = (r + t) * np.cos(np.pi / RING_BOXES)
    edges = np.linspace(-inner, inner, 7)
    for k, (y0, y1) in enumerate(itertools.pairwise(edges)):
        reach = np.sqrt(inner**2 - max(y0**2, y1**2))
        half = ((a - reach) / 2, (y1 - y0) / 2, half_thickness)
        for side in (-1, 1):
            centre = (x + side * (a + reach) / 2, (y0 + y1) / 2, z)
            geoms.append(_box(f"hole{index}_fill{k}_{side:+d}", centre, half))
    for side in (-1, 1):
        centre = (x, side * (a + inner) / 2, z)
        geoms.append(
            _box(f"hole{index}_strip{side:+d}", centre, (a, (a - inner) / 2, half_thickness))
        )
    return geoms


def bar_geoms(bar: BarGeometry) -> list[str]:
    """All geoms of the bar (bar frame): the hole blocks and plain boxes between them."""
    a = bar.width / 2
    offsets = bar.hole_offsets()
    geoms = [g for i, x in enumerate(offsets) for g in hole_geoms(i, x, bar)]
    edges = [-bar.length / 2, *np.ravel([[x - a, x + a] for x in offsets]), bar.length / 2]
    for k in range(0, len(edges), 2):
        x0, x1 = edges[k], edges[k + 1]
        if x1 - x0 > 1e-6:
            centre = ((x0 + x1) / 2, 0.0, -bar.thickness / 2)
            geoms.append(_box(f"bar_block{k // 2}", centre, ((x1 - x0) / 2, a, bar.thickness / 2)))
    return geoms


def fixture_geoms(scene: Scene) -> list[str]:
    """The stationary gripper (fixture frame = bar frame without its slide): a column from the
    table and two jaws clamping the bar's left end."""
    bar = scene.bar
    top = scene.T_base_fixture().position[2]
    end = -bar.length / 2 + 0.01
    column = top - bar.thickness - 0.01
    return [
        _box(
            "fixture_column",
            (end, 0.0, -bar.thickness - 0.01 - column / 2),
            (0.01, 0.025, column / 2),
            cls="fixture",
        ),
        _box(
            "fixture_jaw_low",
            (end, 0.0, -bar.thickness - 0.005),
            (0.01, 0.025, 0.005),
            cls="fixture",
        ),
        _box("fixture_jaw_high", (end, 0.0, 0.006), (0.01, 0.022, 0.006), cls="fixture"),
    ]


def camera_xyaxes(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """MuJoCo camera axes (x right, y up; it looks along −z) from a position and a target."""
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.concatenate((right, np.cross(right, forward)))


def _frame(pose: Pose) -> str:
    return f'pos="{_vector(pose.position)}" quat="{_vector(pose.quaternion)}"'


#: Name of the calibration plate's texture (and of its body, geom and material).
BOARD_NAME = "calibration_board"


@dataclass(frozen=True)
class BoardPlate:
    """A flat plate in the cell: a rectangle (MuJoCo plane geom) whose texture `paint_board`
    fills; a calibration board seen by the camera, or, with `solid`, a whiteboard the bolt
    touches (it collides like the bar).

    Attributes
    ----------
    T_base_plate : Pose
        Centre of the plate's face; z out of the face (towards the viewer), x and y along
        its sides.
    size : (float, float)
        Side lengths [m] along the plate's x and y.
    texture_px : (int, int)
        Width and height of the texture [px]: its column 0 lies at the plate's −x edge and
        its row 0 at the plate's +y edge (an image seen from the front, as printed).
    solid : bool
        Whether the tool collides with it.
    """

    T_base_plate: Pose
    size: tuple[float, float]
    texture_px: tuple[int, int]
    solid: bool = False


def paint_board(model: mujoco.MjModel, image: NDArray) -> None:
    """Write `image` ((H, W) grey or (H, W, 3) RGB, uint8, of the plate's texture_px) into the
    plate's texture in the compiled `model` (built with a `BoardPlate`); renderers made
    afterwards show it.

    Raises
    ------
    InvalidInputError
        If the model has no plate or the image is not of its texture's size.
    """
    texture = next((t for t in range(model.ntex) if model.texture(t).name == BOARD_NAME), None)
    if texture is None:
        raise InvalidInputError("the model has no calibration plate (cell_xml(board=...))")
    shape = (int(model.tex_height[texture]), int(model.tex_width[texture]))
    channels = int(model.tex_nchannel[texture])
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.shape[:2] != shape or image.ndim not in (2, 3):
        raise InvalidInputError(
            f"the plate's image must be uint8 of {shape[0]} × {shape[1]} px, got {image.dtype} "
            f"{image.shape}"
        )
    rgb = np.broadcast_to(image.reshape(*shape, -1), (*shape, channels))
    start = int(model.tex_adr[texture])
    model.tex_data[start : start + rgb.size] = rgb.ravel()


def _board_xml(board: BoardPlate | None) -> tuple[str, str]:
    """(asset, body) MJCF of the calibration plate; empty without one."""
    if board is None:
        return "", ""
    width, height = board.texture_px
    asset = (
        f'\n    <texture name="{BOARD_NAME}" type="2d" builtin="flat" width="{width}" '
        f'height="{height}" rgb1="1 1 1"/>'
        f'\n    <material name="{BOARD_NAME}" texture="{BOARD_NAME}" texrepeat="1 1"/>'
    )
    half = _vector(np.asarray(board.size) / 2)
    contact = f' contype="2" conaffinity="1" {BOARD_CONTACT}' if board.solid else ""
    body = (
        f'\n    <body name="{BOARD_NAME}" {_frame(board.T_base_plate)}><geom name="{BOARD_NAME}" '
        f'type="plane" size="{half} 0.001" material="{BOARD_NAME}"{contact}/></body>'
    )
    return asset, body


def cell_xml(
    scene: Scene, tool: ToolGeometry | None = None, board: BoardPlate | None = None
) -> str:
    """The MJCF text of the cell for `scene` (with a calibration plate where `board` is
    given; without one, the model is the same as ever)."""
    tool = tool or ToolGeometry()
    board_asset, board_body = _board_xml(board)
    look = scene.appearance
    fovy = np.degrees(2 * np.arctan(IMAGE_HEIGHT / 2 / FOCAL_PX))
    fixture = "\n".join(fixture_geoms(scene))
    bar = "\n".join(bar_geoms(scene.bar))
    xyaxes = _vector(camera_xyaxes(CAMERA_POSITION, CAMERA_TARGET))
    return f"""<mujoco model="hrca_cell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast" solver="Newton" cone="elliptic"
          iterations="50" tolerance="1e-8">
    <flag multiccd="disable"/>
  </option>
  <visual>
    <global offwidth="{IMAGE_WIDTH}" offheight="{IMAGE_HEIGHT}"/>
    <quality shadowsize="0" offsamples="0"/>
    <map znear="0.01" zfar="4"/>
    <headlight ambient="{_vector([look.ambient] * 3)}" diffuse="0.2 0.2 0.2" specular="0 0 0"/>
  </visual>
  <default>
    <geom contype="0" conaffinity="0" friction="0.3 0.005 0.0001"/>
    <default class="link"><geom rgba="0.92 0.92 0.90 1"/></default>
    <default class="tool"><geom rgba="0.25 0.25 0.28 1"/></default>
    <default class="finger">
      <geom contype="1" conaffinity="2" rgba="0.3 0.3 0.3 1" {CONTACT}/>
    </default>
    <default class="peg">
      <geom contype="1" conaffinity="2" rgba="0.78 0.74 0.55 1" {CONTACT}/>
    </default>
    <default class="bar">
      <geom contype="2" conaffinity="1" rgba="{_vector(look.bar_rgba)}" {CONTACT}/>
    </default>
    <default class="fixture">
      <geom contype="2" conaffinity="1" rgba="{_vector(look.fixture_rgba)}" {CONTACT}/>
    </default>
  </default>
  <asset>
    <texture name="table" type="2d" builtin="checker" width="256" height="256"
             rgb1="{_vector(look.table_rgb1)}" rgb2="{_vector(look.table_rgb2)}"/>
    <material name="table" texture="table" texrepeat="8 8"/>
    <mesh name="peg_tip" vertex="{chamfered_peg_tip(tool)}"/>{board_asset}
  </asset>
  <worldbody>
    <light name="main" pos="{_vector(look.light_position)}" dir="0 0.2 -1"
           diffuse="{_vector([look.light_intensity] * 3)}" specular="0.1 0.1 0.1"
           castshadow="false"/>
    <geom name="table" type="plane" size="1.2 1.2 0.01" material="table" contype="4"
          conaffinity="4"/>
    <camera name="d435" pos="{_vector(CAMERA_POSITION)}" xyaxes="{xyaxes}" fovy="{fovy:.10f}"/>
    <body name="fixture" {_frame(scene.T_base_fixture())}>
      {fixture}
    </body>
    <body name="bar" {_frame(scene.T_base_bar)}>
      {bar}
    </body>{board_body}
    <body name="target" mocap="true"><site name="target" size="0.004" rgba="0 1 0 0.3"/></body>
    {arm_xml(tool)}
    {bolt_xml(tool)}
  </worldbody>
  <equality>
    {grip_weld_xml(tool)}
  </equality>
  <actuator>
    {actuators_xml()}
  </actuator>
  <sensor>
    <force name="ft_force" site="ft"/>
    <torque name="ft_torque" site="ft"/>
  </sensor>
</mujoco>"""
