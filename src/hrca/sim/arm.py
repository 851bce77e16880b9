"""The simulated arm: a 6-DoF arm with the kinematics of a Mitsubishi MELFA RV-5AS-D Assista.

Built from primitive geoms into a `mujoco.MjSpec`, one function per part (`add_arm`,
`add_tool`, `add_bolt`, `add_grip_weld`, `add_actuators`; `hrca.sim.model` puts them in the
cell). Dimensions follow the published figures (maximum reach 910 mm to the wrist centre,
5 kg payload, about 32 kg arm); the split of that reach between the links, the link masses
and the joint ranges are close to the RV-5AS-D's but not read off its drawings: check them
against the robot's manual before relying on them for anything but simulation.

Zero pose: upper arm vertical, forearm and tool pointing along base +x. Joints (all hinges):
J1 waist (z), J2 shoulder (y), J3 elbow (y), J4 forearm roll (x), J5 wrist pitch (y),
J6 flange roll (x).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

#: Base top to shoulder axis, shoulder to elbow, elbow to wrist centre, wrist centre to
#: flange [m]. Upper arm + forearm = 910 mm, the arm's reach.
BASE_HEIGHT = 0.295
UPPER_ARM = 0.450
FOREARM = 0.460
FLANGE = 0.085

JOINT_NAMES = ("j1", "j2", "j3", "j4", "j5", "j6")
#: Joint limits [rad] (close to the RV-5AS-D's ±240°, ±148°, ..., in this model's zero pose).
JOINT_LIMITS = np.radians(
    [
        [-240.0, 240.0],
        [-120.0, 120.0],
        [-150.0, 130.0],
        [-200.0, 200.0],
        [-120.0, 120.0],
        [-360.0, 360.0],
    ]
)
#: Joint damping [N·m·s/rad] (viscous friction left after the drives' own compensation) and
#: armature (reflected rotor inertia) [kg·m²].
DAMPING = (2.0, 2.0, 1.5, 0.4, 0.4, 0.3)
ARMATURE = (1.2, 1.2, 0.6, 0.15, 0.15, 0.08)
#: Servo stiffness [N·m/rad] and damping [N·m·s/rad] of the joint position controllers.
SERVO_KP = (2.0e4, 2.0e4, 1.2e4, 3.0e3, 3.0e3, 2.0e3)
SERVO_KV = (6.0e2, 6.0e2, 3.5e2, 6.0e1, 6.0e1, 4.0e1)
#: Masses of link1..link6 [kg] (the base's is its geom's volume at the default density: it
#: does not move).
LINK_MASSES = (8.0, 7.0, 3.5, 2.0, 1.2, 0.3)
#: Joint torque limits [N·m].
TORQUE_LIMITS = (400.0, 400.0, 250.0, 60.0, 60.0, 40.0)
#: A ready pose [rad]: tool pointing down above the table in front of the robot.
READY = np.radians([0.0, 5.0, 20.0, 0.0, 65.0, 180.0])


@dataclass(frozen=True)
class ToolGeometry:
    """The tool: F/T sensor puck, two-finger gripper and the bolt it holds (SI units).

    The bolt is a peg of `peg_radius` whose tip has a `chamfer` × 45° chamfer; `peg_length`
    sticks out of the fingers. A collar of `collar_radius` × `collar_thickness` sits with its
    face `collar_height` above the tip, past the 15 mm the skills insert, so that a released
    bolt seats on the bar instead of falling through the hole; it has no mass of its own (the
    bolt's `peg_mass` and its centre of mass are as without it). The tool centre point (TCP)
    is the centre of the tip face; the tool z axis runs along the bolt, out of the tool.

    Parameters
    ----------
    sensor_radius, sensor_height : float
        The F/T sensor puck on the flange [m].
    sensor_mass : float
        Its mass [kg] (above its measuring face: not in what it reads).
    gripper_height : float
        The gripper's body, from the sensor's measuring face [m].
    gripper_mass : float
        Its mass [kg].
    finger_length : float
        The fingers, below the gripper's body [m].
    finger_mass : float
        Mass of each finger [kg].
    peg_radius : float
        The bolt's radius [m].
    peg_length : float
        How far the bolt sticks out of the fingers [m].
    peg_mass : float
        The bolt's mass [kg].
    chamfer : float
        The 45° chamfer of the bolt's tip [m].
    collar_radius, collar_thickness : float
        The bolt's collar [m].
    collar_height : float
        The collar's lower face above the tip [m].
    """

    sensor_radius: float = 0.040
    sensor_height: float = 0.030
    sensor_mass: float = 0.25
    gripper_height: float = 0.060
    gripper_mass: float = 0.80
    finger_length: float = 0.040
    finger_mass: float = 0.05
    peg_radius: float = 0.004
    peg_length: float = 0.045
    peg_mass: float = 0.03
    chamfer: float = 0.001
    collar_radius: float = 0.0065
    collar_thickness: float = 0.003
    collar_height: float = 0.017

    @property
    def flange_to_tcp(self) -> float:
        """Distance from the flange to the TCP along the tool axis [m]."""
        return self.sensor_height + self.gripper_height + self.finger_length + self.peg_length

    @property
    def mass(self) -> float:
        """Mass below the F/T sensor's measuring face: gripper, fingers and bolt [kg]."""
        return self.gripper_mass + 2 * self.finger_mass + self.peg_mass


#: Length of the bolt's tip mesh [m]: the chamfer, then full radius for the rest of it.
TIP_LENGTH = 0.006

#: Weld of the bolt to the gripper: the stiffest reference MuJoCo keeps stable at 1 ms steps
#: (time constant 2 steps [s], critically damped) and the largest impedance (0.9999), so that
#: under tens of N the bolt stays within 1e-6 m of the fingers.
GRIP_SOLREF = (0.002, 1.0)
#: solimp: dmin, dmax, width [m], midpoint, power.
GRIP_SOLIMP = (0.9999, 0.9999, 0.001, 0.5, 2.0)


def chamfered_peg_tip(tool: ToolGeometry, n: int = 32) -> NDArray:
    """Vertices (3n, 3) [m] of the convex tip of the bolt (bolt frame: z along the bolt away
    from the gripper, tip face at z = 0): a ring of radius r − chamfer at the tip, one of
    radius r a chamfer higher, and one of radius r at TIP_LENGTH, so the shaft meets the
    hole's rim on a smooth, obtuse edge."""
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack((np.cos(angles), np.sin(angles)), axis=1)
    tip = np.column_stack((ring * (tool.peg_radius - tool.chamfer), np.zeros(n)))
    shoulder = np.column_stack((ring * tool.peg_radius, -np.full(n, tool.chamfer)))
    shank = np.column_stack((ring * tool.peg_radius, -np.full(n, TIP_LENGTH)))
    return np.concatenate((tip, shoulder, shank))


def _link(
    parent: mujoco.MjsBody, index: int, pos: Sequence[float], axis: Sequence[float], **frame
) -> mujoco.MjsBody:
    """Body link{index + 1} at `pos` [m] in `parent`'s frame (further orientation in
    `frame`, e.g. zaxis), gravity compensated, turning about joint JOINT_NAMES[index] along
    `axis` (its own frame) with that joint's range, damping and armature."""
    body = parent.add_body(name=f"link{index + 1}", pos=pos, gravcomp=1.0, **frame)
    body.add_joint(
        name=JOINT_NAMES[index],
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=axis,
        range=JOINT_LIMITS[index],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        damping=DAMPING[index],
        armature=ARMATURE[index],
    )
    return body


def add_arm(parent: mujoco.MjsBody, link: mujoco.MjsDefault) -> mujoco.MjsBody:
    """The arm's chain of bodies under `parent` (at the base frame): base, then link1..link6
    on joints j1..j6, each with one geom of class `link` and its LINK_MASSES.

    Returns
    -------
    mujoco.MjsBody
        link6, the flange: origin at the flange face, z along the tool axis (base +x in the
        zero pose), where `add_tool` mounts the tool.
    """
    mass = LINK_MASSES
    cylinder, capsule = mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_CAPSULE
    base = parent.add_body(name="base")
    base.add_geom(link, name="base", type=cylinder, size=[0.09, 0.06, 0.0], pos=[0, 0, 0.06])
    # link1: waist; shoulder axis BASE_HEIGHT above the base's bottom.
    link1 = _link(base, 0, [0, 0, 0.12], [0, 0, 1])
    link1.add_geom(link, type=cylinder, size=[0.075, 0.0875, 0.0], pos=[0, 0, 0.0875], mass=mass[0])
    # link2: upper arm, up along z.
    link2 = _link(link1, 1, [0, 0, BASE_HEIGHT - 0.12], [0, 1, 0])
    link2.add_geom(
        link, type=capsule, fromto=[0, 0, 0, 0, 0, UPPER_ARM], size=[0.06, 0, 0], mass=mass[1]
    )
    # link3: elbow and the first 0.20 m of the forearm, along x.
    link3 = _link(link2, 2, [0, 0, UPPER_ARM], [0, 1, 0])
    link3.add_geom(
        link, type=capsule, fromto=[0, 0, 0, 0.20, 0, 0], size=[0.05, 0, 0], mass=mass[2]
    )
    # link4: the rest of the forearm, rolling about x, to the wrist centre.
    link4 = _link(link3, 3, [0.20, 0, 0], [1, 0, 0])
    link4.add_geom(
        link, type=capsule, fromto=[0, 0, 0, FOREARM - 0.20, 0, 0], size=[0.04, 0, 0], mass=mass[3]
    )
    # link5: the wrist, pitching about y.
    link5 = _link(link4, 4, [FOREARM - 0.20, 0, 0], [0, 1, 0])
    link5.add_geom(link, type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.045, 0, 0], mass=mass[4])
    # link6: the flange, FLANGE past the wrist centre, its z along base +x, rolling about z.
    link6 = _link(link5, 5, [FLANGE, 0, 0], [0, 0, 1], zaxis=[1, 0, 0])
    link6.add_geom(link, type=cylinder, size=[0.035, 0.01, 0.0], pos=[0, 0, -0.01], mass=mass[5])
    return link6


def add_tool(
    flange: mujoco.MjsBody,
    tool: ToolGeometry,
    housing: mujoco.MjsDefault,
    finger: mujoco.MjsDefault,
) -> mujoco.MjsBody:
    """The tool on the `flange` (`add_arm`'s link6; tool z along its z): body ft_sensor (the
    puck, of class `housing`), and on its measuring face body gripper with site ft (the
    sensor's frame), geom gripper (class `housing`), geoms finger_left and finger_right
    (class `finger`, they touch the bar) and site tcp (the tool centre point: where the held
    bolt's tip is), all gravity compensated.

    Returns
    -------
    mujoco.MjsBody
        The gripper: origin at the sensor's measuring face, `tool.sensor_height` from the
        flange; the bolt's weld holds on to it (`add_grip_weld`).
    """
    box = mujoco.mjtGeom.mjGEOM_BOX
    s_h, g_h = tool.sensor_height, tool.gripper_height
    sensor = flange.add_body(name="ft_sensor", gravcomp=1.0)
    sensor.add_geom(
        housing,
        name="ft_sensor",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[tool.sensor_radius, s_h / 2, 0.0],
        pos=[0, 0, s_h / 2],
        mass=tool.sensor_mass,
        rgba=[0.15, 0.15, 0.15, 1.0],
    )
    gripper = sensor.add_body(name="gripper", pos=[0, 0, s_h], gravcomp=1.0)
    # Sites are spheres: size[0] is the radius [m], the rest MuJoCo's default (0.005).
    gripper.add_site(name="ft", size=[0.005, 0.005, 0.005])
    gripper.add_geom(
        housing,
        name="gripper",
        type=box,
        size=[0.03, 0.045, g_h / 2],
        pos=[0, 0, g_h / 2],
        mass=tool.gripper_mass,
    )
    finger_z = g_h + tool.finger_length / 2  # gripper frame
    for name, side in (("finger_left", 1), ("finger_right", -1)):
        gripper.add_geom(
            finger,
            name=name,
            type=box,
            size=[0.008, 0.006, tool.finger_length / 2],
            pos=[0, side * (tool.peg_radius + 0.006), finger_z],
            mass=tool.finger_mass,
        )
    gripper.add_site(name="tcp", pos=[0, 0, tool.flange_to_tcp - s_h], size=[0.003, 0.005, 0.005])
    return gripper


def add_bolt(
    spec: mujoco.MjSpec, parent: mujoco.MjsBody, tool: ToolGeometry, peg: mujoco.MjsDefault
) -> mujoco.MjsBody:
    """The bolt as a free body under `parent` (the world; after the arm, so that the arm's
    joints stay the first six of qpos and qvel), and its tip's mesh peg_tip in `spec`.

    Body frame: origin at the centre of the tip face, z along the bolt away from the gripper
    (the tool frame while held); site bolt_tip there. Geoms (class `peg`): peg (the shaft,
    from 10 mm up in the gripper to TIP_LENGTH above the tip) and peg_tip (the chamfered tip),
    `peg_mass` [kg] in all, and the massless peg_collar. `SimCell.reset` puts the body in the
    fingers.
    """
    spec.add_mesh(name="peg_tip", uservert=chamfered_peg_tip(tool).ravel().tolist())
    cylinder = mujoco.mjtGeom.mjGEOM_CYLINDER
    tcp = tool.flange_to_tcp
    peg_top = tool.sensor_height + tool.gripper_height - 0.01  # 10 mm up into the gripper
    shaft_length = tcp - TIP_LENGTH - peg_top
    c = tool.collar_thickness
    bolt = parent.add_body(name="bolt")
    bolt.add_freejoint(name="bolt")
    bolt.add_geom(
        peg,
        name="peg",
        type=cylinder,
        size=[tool.peg_radius, shaft_length / 2, 0.0],
        pos=[0, 0, peg_top - tcp + shaft_length / 2],
        mass=tool.peg_mass * 0.95,
    )
    bolt.add_geom(
        peg,
        name="peg_tip",
        type=mujoco.mjtGeom.mjGEOM_MESH,
        meshname="peg_tip",
        mass=tool.peg_mass * 0.05,
    )
    bolt.add_geom(
        peg,
        name="peg_collar",
        type=cylinder,
        size=[tool.collar_radius, c / 2, 0.0],
        pos=[0, 0, -tool.collar_height - c / 2],
        mass=0.0,
    )
    bolt.add_site(name="bolt_tip", size=[0.003, 0.005, 0.005])
    return bolt


def add_grip_weld(spec: mujoco.MjSpec, tool: ToolGeometry) -> mujoco.MjsEquality:
    """The weld "grip" that holds the bolt in the gripper, the bolt's tip at the tcp site
    (relative pose: `flange_to_tcp − sensor_height` [m] along the gripper's z, no turn),
    GRIP_SOLREF and GRIP_SOLIMP; `SimGripper` turns it off and on."""
    z = tool.flange_to_tcp - tool.sensor_height
    return spec.add_equality(
        name="grip",
        type=mujoco.mjtEq.mjEQ_WELD,
        objtype=mujoco.mjtObj.mjOBJ_BODY,
        name1="gripper",
        name2="bolt",
        # anchor (3,) [m], then the relative pose: position (3,) [m], quaternion (4,), then
        # the torque scale.
        data=[0, 0, 0, 0, 0, z, 1, 0, 0, 0, 1, 0],
        solref=GRIP_SOLREF,
        solimp=GRIP_SOLIMP,
    )


def add_actuators(spec: mujoco.MjSpec) -> None:
    """Joint position servos servo_j1..servo_j6 (SERVO_KP, SERVO_KV, within TORQUE_LIMITS,
    their controls in the joint ranges [rad]), then spring_0..spring_5: a Cartesian
    spring-damper on the tcp site towards the `target` site, one per axis of the target's
    frame (force x, y, z, then torque x, y, z), off until stiffness mode sets its gains; its
    control input is the target's velocity, so the damper acts on the velocity relative to
    the target."""
    for i, name in enumerate(JOINT_NAMES):
        servo = spec.add_actuator(
            name=f"servo_{name}",
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            target=name,
            forcerange=[-TORQUE_LIMITS[i], TORQUE_LIMITS[i]],
            ctrlrange=JOINT_LIMITS[i],
        )
        servo.set_to_position(kp=SERVO_KP[i], kv=SERVO_KV[i])
    for axis in range(6):
        spec.add_actuator(
            name=f"spring_{axis}",
            trntype=mujoco.mjtTrn.mjTRN_SITE,
            target="tcp",
            refsite="target",
            gear=np.eye(6)[axis],
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=np.zeros(10),
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=np.zeros(10),
            ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
        )
