"""The cell's MuJoCo model as `cell_model` builds it: what is in it, where, how heavy, how it
touches, and what it renders to."""

import dataclasses

import mujoco
import numpy as np
import pytest

from hrca.geometry import Pose
from hrca.sim.arm import (
    GRIP_SOLIMP,
    GRIP_SOLREF,
    JOINT_LIMITS,
    JOINT_NAMES,
    LINK_MASSES,
    SERVO_KP,
    SERVO_KV,
    TORQUE_LIMITS,
    ToolGeometry,
)
from hrca.sim.model import (
    BOARD_FRICTION,
    BOARD_NAME,
    BOARD_SOLIMP,
    BOARD_SOLREF,
    CONTACT_SOLIMP,
    CONTACT_SOLREF,
    FRICTION,
    RING_BOXES,
    RING_THICKNESS,
    BoardPlate,
    cell_model,
    cell_spec,
)
from hrca.sim.scene import sample_scene

OBJ = mujoco.mjtObj
BOARD = BoardPlate(Pose([0.5, 0.0, 0.13]), (0.2, 0.15), (90, 60))


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return cell_model(sample_scene(0))


def names(model, kind: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, kind, i) for i in range(count)]


def test_bodies_come_in_the_documented_order(model):
    bodies = names(model, OBJ.mjOBJ_BODY, model.nbody)
    arm = ["base", *[f"link{i}" for i in range(1, 7)], "ft_sensor", "gripper"]
    assert bodies == ["world", "fixture", "bar", "target", *arm, "bolt"]
    assert names(model, OBJ.mjOBJ_SITE, model.nsite) == ["target", "ft", "tcp", "bolt_tip"]
    assert names(model, OBJ.mjOBJ_CAMERA, model.ncam) == ["d435"]
    assert names(model, OBJ.mjOBJ_LIGHT, model.nlight) == ["main"]
    assert names(model, OBJ.mjOBJ_MESH, model.nmesh) == ["peg_tip"]
    assert names(model, OBJ.mjOBJ_TEXTURE, model.ntex) == ["table"]
    assert model.body("target").mocapid[0] == 0


def test_the_arm_joints_come_first_then_the_bolt_free_joint(model):
    assert names(model, OBJ.mjOBJ_JOINT, model.njnt) == [*JOINT_NAMES, "bolt"]
    assert model.nq == 6 + 7
    assert model.nv == 6 + 6
    assert model.jnt_type[6] == mujoco.mjtJoint.mjJNT_FREE
    assert model.jnt_qposadr[6] == 6
    np.testing.assert_array_equal(model.jnt_range[:6], JOINT_LIMITS)
    assert np.all(model.jnt_limited[:6])


def test_masses_of_the_links_and_the_tool(model):
    links = [model.body(f"link{i}").mass[0] for i in range(1, 7)]
    np.testing.assert_allclose(links, LINK_MASSES, atol=1e-12)
    tool = ToolGeometry()
    below_sensor = model.body("gripper").mass[0] + model.body("bolt").mass[0]
    np.testing.assert_allclose(below_sensor, tool.mass, atol=1e-12)
    np.testing.assert_allclose(model.body("bolt").mass[0], tool.peg_mass, atol=1e-12)
    assert model.geom("peg_collar").id in np.flatnonzero(model.geom_bodyid == model.body("bolt").id)
    assert all(model.body_gravcomp[model.body(name).id] == 1.0 for name in ("link1", "gripper"))


def test_each_hole_is_a_ring_of_24_boxes_whose_inner_faces_bound_it(model):
    scene = sample_scene(0)
    bar = model.body("bar").id
    ring_names = [n for n in names(model, OBJ.mjOBJ_GEOM, model.ngeom) if n and "_ring" in n]
    assert len(ring_names) == scene.bar.n_holes * RING_BOXES == 72
    for index, x in enumerate(scene.bar.hole_offsets()):
        for k in range(RING_BOXES):
            g = model.geom(f"hole{index}_ring{k}")
            assert g.bodyid[0] == bar
            assert g.type[0] == mujoco.mjtGeom.mjGEOM_BOX
            radial = np.hypot(g.pos[0] - x, g.pos[1])  # bar frame
            np.testing.assert_allclose(radial - g.size[0], scene.bar.hole_radius, atol=1e-12)
            np.testing.assert_allclose(2 * g.size[0], RING_THICKNESS, atol=1e-12)


def test_only_the_tool_and_the_work_collide_with_the_contact_settings(model):
    colliding = np.flatnonzero(model.geom_contype | model.geom_conaffinity)
    table = model.geom("table").id
    expected = {"finger_left", "finger_right", "peg", "peg_tip", "peg_collar", "table"}
    found = {model.geom(g).name for g in colliding}
    assert expected <= found
    assert all(n.startswith(("hole", "bar_block", "fixture_")) for n in found - expected)
    for g in colliding:
        if g == table:
            continue
        np.testing.assert_array_equal(model.geom_solref[g], CONTACT_SOLREF)
        np.testing.assert_array_equal(model.geom_solimp[g], CONTACT_SOLIMP)
    # The tool (1) and the work (2) touch each other only; the table (4) touches neither.
    tool, work = model.geom("peg").id, model.geom("hole0_ring0").id
    assert model.geom_contype[tool] & model.geom_conaffinity[work]
    assert model.geom_contype[tool] & model.geom_conaffinity[tool] == 0
    assert (
        model.geom_contype[table] & (model.geom_conaffinity[tool] | model.geom_conaffinity[work])
        == 0
    )
    np.testing.assert_array_equal(model.geom_friction, np.tile(FRICTION, (model.ngeom, 1)))


def test_physics_options(model):
    assert model.opt.timestep == 0.001
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert (model.opt.iterations, model.opt.tolerance) == (50, 1e-8)
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_MULTICCD


def test_the_grip_weld_holds_the_bolt_tip_at_the_tcp(model):
    tool = ToolGeometry()
    weld = model.equality("grip")
    assert weld.type[0] == mujoco.mjtEq.mjEQ_WELD
    assert (weld.obj1id[0], weld.obj2id[0]) == (model.body("gripper").id, model.body("bolt").id)
    np.testing.assert_allclose(
        weld.data[3:10], [0, 0, tool.flange_to_tcp - tool.sensor_height, 1, 0, 0, 0], atol=1e-15
    )
    np.testing.assert_array_equal(weld.solref, GRIP_SOLREF)
    np.testing.assert_array_equal(weld.solimp, GRIP_SOLIMP)
    np.testing.assert_allclose(model.site("tcp").pos, weld.data[3:6], atol=1e-15)


def test_actuators_six_servos_then_six_cartesian_springs(model):
    assert model.nu == 12
    for i, joint in enumerate(JOINT_NAMES):
        servo = model.actuator(f"servo_{joint}")
        assert servo.id == i
        assert servo.trnid[0] == model.joint(joint).id
        np.testing.assert_array_equal(servo.gainprm[:1], [SERVO_KP[i]])
        np.testing.assert_array_equal(servo.biasprm[:3], [0.0, -SERVO_KP[i], -SERVO_KV[i]])
        np.testing.assert_array_equal(servo.forcerange, [-TORQUE_LIMITS[i], TORQUE_LIMITS[i]])
        np.testing.assert_array_equal(servo.ctrlrange, JOINT_LIMITS[i])
    for axis in range(6):
        spring = model.actuator(f"spring_{axis}")
        assert spring.id == 6 + axis
        assert spring.trntype[0] == mujoco.mjtTrn.mjTRN_SITE
        assert spring.trnid.tolist() == [model.site("tcp").id, model.site("target").id]
        np.testing.assert_array_equal(spring.gear, np.eye(6)[axis])
        assert not spring.ctrllimited[0]
        assert not np.any(spring.gainprm)
        assert not np.any(spring.biasprm)


def test_the_force_torque_sensor_reads_at_the_ft_site(model):
    assert names(model, OBJ.mjOBJ_SENSOR, model.nsensor) == ["ft_force", "ft_torque"]
    np.testing.assert_array_equal(
        model.sensor_type, [mujoco.mjtSensor.mjSENS_FORCE, mujoco.mjtSensor.mjSENS_TORQUE]
    )
    assert model.sensor_objid.tolist() == [model.site("ft").id] * 2
    assert model.nsensordata == 6


def test_renders_to_the_camera_image_size(model):
    assert (model.vis.global_.offwidth, model.vis.global_.offheight) == (640, 480)
    assert (model.vis.quality.shadowsize, model.vis.quality.offsamples) == (0, 0)
    np.testing.assert_allclose(
        480 / 2 / np.tan(np.radians(model.cam_fovy[0]) / 2), 615.0, atol=1e-9
    )
    assert model.light("main").castshadow[0] == 0
    assert (model.tex_width[0], model.tex_height[0]) == (256, 256)


def test_the_bolt_tip_is_a_chamfered_mesh_at_the_tip_of_the_bolt():
    tool = ToolGeometry(peg_radius=0.0039, chamfer=0.0008)
    model = cell_model(sample_scene(0), tool)
    tip = model.geom("peg_tip")
    assert tip.bodyid[0] == model.body("bolt").id
    # MuJoCo keeps the vertices in the mesh's inertial frame, which the geom's pose places.
    stored = model.mesh_vert[: model.mesh_vertnum[0]].astype(float)
    rotation = np.empty(9)
    mujoco.mju_quat2Mat(rotation, tip.quat)
    vertices = tip.pos + stored @ rotation.reshape(3, 3).T  # bolt frame
    assert len(vertices) == 96
    radii = np.hypot(vertices[:, 0], vertices[:, 1])
    face = np.abs(vertices[:, 2]) < 1e-8  # the tip face
    assert np.count_nonzero(face) == 32
    np.testing.assert_allclose(radii[face], tool.peg_radius - tool.chamfer, atol=1e-8)
    np.testing.assert_allclose(radii[~face], tool.peg_radius, atol=1e-8)
    np.testing.assert_allclose(vertices[:, 2].min(), -0.006, atol=1e-8)
    np.testing.assert_allclose(
        model.site("tcp").pos[2], tool.flange_to_tcp - tool.sensor_height, atol=1e-15
    )


def test_a_board_adds_a_textured_plate_solid_only_when_asked():
    without = cell_model(sample_scene(0))
    visual = cell_model(sample_scene(0), board=BOARD)
    solid = cell_model(sample_scene(0), board=dataclasses.replace(BOARD, solid=True))
    assert BOARD_NAME not in names(without, OBJ.mjOBJ_BODY, without.nbody)
    for model in (visual, solid):
        texture = model.texture(BOARD_NAME)
        assert (texture.width[0], texture.height[0]) == BOARD.texture_px
        plate = model.geom(BOARD_NAME)
        np.testing.assert_array_equal(plate.size, [0.1, 0.075, 0.001])
        assert model.body(BOARD_NAME).id == 3  # after the bar, before the target
    assert visual.geom(BOARD_NAME).contype[0] == visual.geom(BOARD_NAME).conaffinity[0] == 0
    plate = solid.geom(BOARD_NAME)
    np.testing.assert_array_equal(plate.solref, BOARD_SOLREF)
    np.testing.assert_array_equal(plate.solimp, BOARD_SOLIMP)
    np.testing.assert_array_equal(plate.friction, BOARD_FRICTION)
    assert plate.contype[0] & solid.geom_conaffinity[solid.geom("peg").id]


def test_the_scene_sets_the_placement_and_the_look():
    a, b = sample_scene(0), sample_scene(1)
    ma, mb = cell_model(a), cell_model(b)
    np.testing.assert_allclose(ma.body("bar").pos, a.T_base_bar.position, atol=1e-15)
    assert not np.allclose(ma.body("bar").pos, mb.body("bar").pos)
    np.testing.assert_allclose(
        ma.geom("hole0_ring0").rgba,
        a.appearance.bar_rgba,
        atol=1e-7,  # float32
    )
    np.testing.assert_allclose(ma.vis.headlight.ambient, [a.appearance.ambient] * 3, atol=1e-7)


def test_the_spec_compiles_to_the_same_model_every_time():
    first, second = cell_model(sample_scene(2)), cell_spec(sample_scene(2)).compile()
    np.testing.assert_array_equal(first.geom_pos, second.geom_pos)
    np.testing.assert_array_equal(first.body_inertia, second.body_inertia)
    np.testing.assert_array_equal(first.mesh_vert, second.mesh_vert)
