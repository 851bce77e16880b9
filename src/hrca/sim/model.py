"""The MuJoCo model of the whole cell: table, arm with tool, stationary gripper with the bar,
RGB-D camera, lights, and the target frame of the Cartesian spring. Built as a
`mujoco.MjSpec` from a `Scene`, one function per part, so every placement and look is its own
model; `cell_model` compiles it.

Contact settings follow what keeps a pushed peg stable here (DESIGN.md, simulation facts):
1 ms steps, implicitfast, Newton, elliptic cones, solref 0.004 1, solimp 0.95 0.99 0.001.
Each hole is a ring of 24 boxes; the bolt has a chamfered tip; the bolt is a free body that
the gripper holds by a stiff weld (an equality constraint, since friction grasps creep) and
lets go of by turning the weld off (`hrca.sim.gripper`).

Default classes (`add_classes`) carry what parts share: no collisions and one friction for
all geoms; the colours of the arm, the tool and the bolt; and for the geoms that touch (the
fingers and the bolt, contype 1, against the bar and the fixture, contype 2) the contact's
solref and solimp.

Off by default, a worker's forearm and hand (`add_hand`, `hrca.sim.hand_body`) can reach into
the scene: capsules on a mocap body that the camera sees and nothing touches.

Off by default, a flat calibration plate (`BoardPlate`) can stand in the cell for camera
calibration: a textured, visual-only rectangle whose image `paint_board` writes into the
compiled model before a renderer is made (MuJoCo uploads textures when it creates one).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.sim.arm import ToolGeometry, add_actuators, add_arm, add_bolt, add_grip_weld, add_tool
from hrca.sim.hand_body import HAND_NAME, HAND_PARKED, HandGeometry
from hrca.sim.scene import Appearance, BarGeometry, Scene

TIMESTEP = 0.001
#: The camera: 640 × 480, fx = fy = 615 px (a RealSense D435 colour stream), on a stand in
#: front of the fixture looking down at the bar.
IMAGE_WIDTH, IMAGE_HEIGHT, FOCAL_PX = 640, 480, 615.0
CAMERA_POSITION = np.array([0.50, -0.26, 0.46])
CAMERA_TARGET = np.array([0.50, 0.0, 0.12])
#: Ring of boxes forming each hole: number, radial thickness [m].
RING_BOXES, RING_THICKNESS = 24, 0.003

#: Friction of every geom (sliding, torsional [m], rolling [m]).
FRICTION = (0.3, 0.005, 0.0001)
#: The contact of the parts that touch: solref (time constant [s], damping ratio) and solimp
#: (dmin, dmax, width [m], midpoint, power).
CONTACT_SOLREF = (0.004, 1.0)
CONTACT_SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
#: A whiteboard on its stand gives more than the bar (and a marker glides on it): a 5× slower
#: contact time constant, and its own friction (priority over the bolt's).
BOARD_SOLREF = (0.02, 1.0)
BOARD_SOLIMP = (0.9, 0.95, 0.002, 0.5, 2.0)
BOARD_FRICTION = (0.2, 0.005, 0.0001)
#: Contact bits: the fingers and the bolt (1) touch the bar, the fixture and a solid plate
#: (2); the table (4) touches nothing of the tool.
TOOL_CONTACT, WORK_CONTACT, TABLE_CONTACT = 1, 2, 4


def set_options(spec: mujoco.MjSpec) -> None:
    """Compiler and physics options: angles in radians, limits from ranges, TIMESTEP [s],
    implicitfast, Newton (50 iterations, tolerance 1e-8), elliptic cones, multi-contact CCD
    off."""
    spec.modelname = "hrca_cell"
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.solver = mujoco.mjtSolver.mjSOL_NEWTON
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.iterations = 50
    spec.option.tolerance = 1e-8
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_MULTICCD


def set_visual(spec: mujoco.MjSpec, look: Appearance) -> None:
    """Rendering: an offscreen buffer of the camera's IMAGE_WIDTH × IMAGE_HEIGHT px, no
    shadows and no multisampling, clipping planes at 0.01 and 4 × the model's extent, and a
    headlight of `look.ambient`."""
    spec.visual.global_.offwidth = IMAGE_WIDTH
    spec.visual.global_.offheight = IMAGE_HEIGHT
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    spec.visual.map.znear = 0.01
    spec.visual.map.zfar = 4.0
    spec.visual.headlight.ambient = [look.ambient] * 3
    spec.visual.headlight.diffuse = [0.2, 0.2, 0.2]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]


def add_classes(spec: mujoco.MjSpec, look: Appearance) -> dict[str, mujoco.MjsDefault]:
    """The default classes of the cell's geoms, by name: link, tool and finger (the arm and
    its tool), peg (the bolt), bar and fixture (the bar's colours from `look`); finger, peg,
    bar and fixture collide, with CONTACT_SOLREF and CONTACT_SOLIMP. Every geom, of a class or
    not, starts from no collisions and FRICTION."""
    main = spec.default
    main.geom.contype = 0
    main.geom.conaffinity = 0
    main.geom.friction = FRICTION

    def add(
        name: str, rgba: Sequence[float], contype: int = 0, conaffinity: int = 0
    ) -> mujoco.MjsDefault:
        cls = spec.add_default(name, main)
        cls.geom.rgba = rgba
        if contype:
            cls.geom.contype = contype
            cls.geom.conaffinity = conaffinity
            cls.geom.solref = CONTACT_SOLREF
            cls.geom.solimp = CONTACT_SOLIMP
        return cls

    return {
        "link": add("link", [0.92, 0.92, 0.90, 1.0]),
        "tool": add("tool", [0.25, 0.25, 0.28, 1.0]),
        "finger": add("finger", [0.3, 0.3, 0.3, 1.0], TOOL_CONTACT, WORK_CONTACT),
        "peg": add("peg", [0.78, 0.74, 0.55, 1.0], TOOL_CONTACT, WORK_CONTACT),
        "bar": add("bar", look.bar_rgba, WORK_CONTACT, TOOL_CONTACT),
        "fixture": add("fixture", look.fixture_rgba, WORK_CONTACT, TOOL_CONTACT),
    }


def _add_box(
    body: mujoco.MjsBody,
    cls: mujoco.MjsDefault,
    name: str,
    centre: Sequence[float],
    half: Sequence[float],
    yaw: float = 0.0,
) -> None:
    """A box geom `name` of class `cls` in `body`: centre (3,) [m] and half sizes (3,) [m]
    in the body's frame, turned by `yaw` [rad] about its z."""
    body.add_geom(
        cls,
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=centre,
        size=half,
        quat=[np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)],
    )


def add_hole_block(
    body: mujoco.MjsBody, cls: mujoco.MjsDefault, index: int, x: float, bar: BarGeometry
) -> None:
    """The square block of bar around hole `index` at x [m] (bar frame: origin at the centre
    of the top face, z up): a ring of RING_BOXES boxes hole{index}_ring{k} whose inner faces
    bound the hole, and boxes hole{index}_fill…, hole{index}_strip… filling the rest of the
    block."""
    r, t, z = bar.hole_radius, RING_THICKNESS, -bar.thickness / 2
    half_thickness = bar.thickness / 2
    tangential = (r + t) * np.tan(np.pi / RING_BOXES)
    for k in range(RING_BOXES):
        angle = 2 * np.pi * k / RING_BOXES
        centre = (x + (r + t / 2) * np.cos(angle), (r + t / 2) * np.sin(angle), z)
        _add_box(
            body, cls, f"hole{index}_ring{k}", centre, (t / 2, tangential, half_thickness), angle
        )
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
            _add_box(body, cls, f"hole{index}_fill{k}_{side:+d}", centre, half)
    for side in (-1, 1):
        centre = (x, side * (a + inner) / 2, z)
        _add_box(
            body, cls, f"hole{index}_strip{side:+d}", centre, (a, (a - inner) / 2, half_thickness)
        )


def add_bar(world: mujoco.MjsBody, scene: Scene, cls: mujoco.MjsDefault) -> mujoco.MjsBody:
    """Body bar at `scene.T_base_bar` (bar frame: origin at the centre of the top face, x
    along the bar, z up) with geoms of class `cls`: the hole blocks (`add_hole_block`) and
    plain boxes bar_block{k} between them."""
    bar = scene.bar
    body = world.add_body(
        name="bar", pos=scene.T_base_bar.position, quat=scene.T_base_bar.quaternion
    )
    a = bar.width / 2
    offsets = bar.hole_offsets()
    for i, x in enumerate(offsets):
        add_hole_block(body, cls, i, x, bar)
    edges = [-bar.length / 2, *np.ravel([[x - a, x + a] for x in offsets]), bar.length / 2]
    for k in range(0, len(edges), 2):
        x0, x1 = edges[k], edges[k + 1]
        if x1 - x0 > 1e-6:
            centre = ((x0 + x1) / 2, 0.0, -bar.thickness / 2)
            _add_box(body, cls, f"bar_block{k // 2}", centre, ((x1 - x0) / 2, a, bar.thickness / 2))
    return body


def add_fixture(world: mujoco.MjsBody, scene: Scene, cls: mujoco.MjsDefault) -> mujoco.MjsBody:
    """Body fixture, the stationary gripper, at `scene.T_base_fixture()` (the bar frame
    without its slide), with geoms of class `cls`: a column from the table and two jaws
    clamping the bar's left end."""
    bar = scene.bar
    T_base_fixture = scene.T_base_fixture()
    body = world.add_body(
        name="fixture", pos=T_base_fixture.position, quat=T_base_fixture.quaternion
    )
    end = -bar.length / 2 + 0.01
    column = T_base_fixture.position[2] - bar.thickness - 0.01
    _add_box(
        body,
        cls,
        "fixture_column",
        (end, 0.0, -bar.thickness - 0.01 - column / 2),
        (0.01, 0.025, column / 2),
    )
    _add_box(body, cls, "fixture_jaw_low", (end, 0.0, -bar.thickness - 0.005), (0.01, 0.025, 0.005))
    _add_box(body, cls, "fixture_jaw_high", (end, 0.0, 0.006), (0.01, 0.022, 0.006))
    return body


def add_table(spec: mujoco.MjSpec, look: Appearance) -> None:
    """The table top: a 2.4 × 2.4 m plane in the world at z = 0 with a checker texture of
    `look`'s two colours (texture and material "table"), touching nothing of the tool."""
    spec.add_texture(
        name="table",
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        width=256,
        height=256,
        rgb1=look.table_rgb1,
        rgb2=look.table_rgb2,
    )
    material = spec.add_material(name="table", texrepeat=[8, 8])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "table"
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[1.2, 1.2, 0.01],
        material="table",
        contype=TABLE_CONTACT,
        conaffinity=TABLE_CONTACT,
    )


def add_light(world: mujoco.MjsBody, look: Appearance) -> None:
    """The light "main": a spot at `look.light_position` [m] (base frame) pointing down,
    slightly towards +y, of `look.light_intensity`, casting no shadows."""
    world.add_light(
        name="main",
        pos=look.light_position,
        dir=[0.0, 0.2, -1.0],
        diffuse=[look.light_intensity] * 3,
        specular=[0.1, 0.1, 0.1],
        castshadow=False,
    )


def camera_xyaxes(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """MuJoCo camera axes (x right, y up; it looks along −z) from a position and a target
    (3,) [m], base frame: (6,), x then y."""
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return np.concatenate((right, np.cross(right, forward)))


def add_camera(world: mujoco.MjsBody) -> None:
    """The camera "d435" at CAMERA_POSITION [m] (base frame) looking at CAMERA_TARGET, with
    the vertical field of view of FOCAL_PX over IMAGE_HEIGHT."""
    world.add_camera(
        name="d435",
        pos=CAMERA_POSITION,
        xyaxes=camera_xyaxes(CAMERA_POSITION, CAMERA_TARGET),
        fovy=np.degrees(2 * np.arctan(IMAGE_HEIGHT / 2 / FOCAL_PX)),
    )


def add_target(world: mujoco.MjsBody) -> mujoco.MjsBody:
    """The mocap body "target" with its site "target": the anchor of the Cartesian spring
    (`hrca.sim.arm.add_actuators`), where stiffness mode puts the commanded tool pose."""
    body = world.add_body(name="target", mocap=True)
    body.add_site(name="target", size=[0.004, 0.005, 0.005], rgba=[0.0, 1.0, 0.0, 0.3])
    return body


def add_ft_sensor(spec: mujoco.MjSpec) -> None:
    """Sensors ft_force [N] and ft_torque [N·m]: what the gripper body exerts on its parent
    at the site ft (the F/T sensor's measuring face), in the site's frame."""
    site = mujoco.mjtObj.mjOBJ_SITE
    spec.add_sensor(name="ft_force", type=mujoco.mjtSensor.mjSENS_FORCE, objtype=site, objname="ft")
    spec.add_sensor(
        name="ft_torque", type=mujoco.mjtSensor.mjSENS_TORQUE, objtype=site, objname="ft"
    )


#: Name of the calibration plate's texture (and of its body, geom and material).
BOARD_NAME = "calibration_board"


@dataclass(frozen=True)
class BoardPlate:
    """A flat plate in the cell: a rectangle (MuJoCo plane geom) whose texture `paint_board`
    fills; a calibration board seen by the camera, or, with `solid`, a whiteboard the bolt
    touches (it collides like the bar).

    Parameters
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
        raise InvalidInputError("the model has no calibration plate (cell_model(board=...))")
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


def add_board(spec: mujoco.MjSpec, board: BoardPlate) -> mujoco.MjsBody:
    """The plate `board`: texture and material BOARD_NAME (texture_px, white until
    `paint_board`), and body and plane geom BOARD_NAME at `board.T_base_plate`; visual only,
    or with `board.solid` touching the tool with BOARD_SOLREF, BOARD_SOLIMP and
    BOARD_FRICTION (priority over the bolt's)."""
    width, height = board.texture_px
    spec.add_texture(
        name=BOARD_NAME,
        type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT,
        width=width,
        height=height,
        rgb1=[1.0, 1.0, 1.0],
    )
    material = spec.add_material(name=BOARD_NAME, texrepeat=[1, 1])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = BOARD_NAME
    T = board.T_base_plate
    body = spec.worldbody.add_body(name=BOARD_NAME, pos=T.position, quat=T.quaternion)
    plate = body.add_geom(
        name=BOARD_NAME,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[board.size[0] / 2, board.size[1] / 2, 0.001],
        material=BOARD_NAME,
    )
    if board.solid:
        plate.contype = WORK_CONTACT
        plate.conaffinity = TOOL_CONTACT
        plate.solref = BOARD_SOLREF
        plate.solimp = BOARD_SOLIMP
        plate.priority = 1
        plate.friction = BOARD_FRICTION
    return body


def add_hand(world: mujoco.MjsBody, hand: HandGeometry) -> mujoco.MjsBody:
    """The mocap body HAND_NAME, a worker's forearm and hand: the capsules of
    `hand.capsules()` (geoms named after them, of `hand.rgba`), parked at HAND_PARKED [m]
    (base frame, pointing at the fixture) until `hrca.sim.hand_body.SimHand` moves it.
    Visual only: its geoms collide with nothing (contype and conaffinity 0), so the robot,
    the bolt and the bar pass through it; it has no joint, so the physics is the same with it
    as without."""
    body = world.add_body(
        name=HAND_NAME, mocap=True, pos=HAND_PARKED, quat=[0.0, 0.0, 0.0, 1.0]
    )  # turned by π about z: pointing towards the robot
    for name, start, end, radius in hand.capsules():
        body.add_geom(
            name=name,
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[*start, *end],
            size=[radius, 0.0, 0.0],
            rgba=hand.rgba,
            contype=0,
            conaffinity=0,
        )
    return body


def cell_spec(
    scene: Scene,
    tool: ToolGeometry | None = None,
    board: BoardPlate | None = None,
    hand: HandGeometry | None = None,
) -> mujoco.MjSpec:
    """The MuJoCo spec of the cell for `scene`, with the tool `tool` (default
    `ToolGeometry()`), a plate where `board` is given and a worker's hand where `hand` is
    given (without them, nothing of either is in the model). Base frame = world frame: the
    robot base on the table top, z up.

    Bodies in this order (their ids follow it): fixture, bar, the plate, target, the arm
    (base, link1..link6, ft_sensor, gripper), bolt, the hand; so the arm's joints are the
    first six of qpos and qvel, then the bolt's free joint, and the target is mocap body 0
    (the hand 1). Actuators: the six joint servos, then the six Cartesian springs.
    """
    tool = tool or ToolGeometry()
    look = scene.appearance
    spec = mujoco.MjSpec()
    set_options(spec)
    set_visual(spec, look)
    classes = add_classes(spec, look)
    world = spec.worldbody
    add_light(world, look)
    add_table(spec, look)
    add_camera(world)
    add_fixture(world, scene, classes["fixture"])
    add_bar(world, scene, classes["bar"])
    if board is not None:
        add_board(spec, board)
    add_target(world)
    flange = add_arm(world, classes["link"])
    add_tool(flange, tool, classes["tool"], classes["finger"])
    add_bolt(spec, world, tool, classes["peg"])
    if hand is not None:
        add_hand(world, hand)
    add_grip_weld(spec, tool)
    add_actuators(spec)
    add_ft_sensor(spec)
    return spec


def cell_model(
    scene: Scene,
    tool: ToolGeometry | None = None,
    board: BoardPlate | None = None,
    hand: HandGeometry | None = None,
) -> mujoco.MjModel:
    """The compiled model of `cell_spec(scene, tool, board, hand)`."""
    return cell_spec(scene, tool, board, hand).compile()
