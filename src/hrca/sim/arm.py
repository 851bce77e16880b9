"""The simulated arm: a 6-DoF arm with the kinematics of a Mitsubishi MELFA RV-5AS-D Assista.

Built from primitive geoms. Dimensions follow the published figures (maximum reach 910 mm to
the wrist centre, 5 kg payload, about 32 kg arm); the split of that reach between the links,
the link masses and the joint ranges are close to the RV-5AS-D's but not read off its
drawings: check them against the robot's manual before relying on them for anything but
simulation.

Zero pose: upper arm vertical, forearm and tool pointing along base +x. Joints (all hinges):
J1 waist (z), J2 shoulder (y), J3 elbow (y), J4 forearm roll (x), J5 wrist pitch (y),
J6 flange roll (x).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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


def chamfered_peg_tip(tool: ToolGeometry, n: int = 32) -> str:
    """Vertices of the convex tip of the bolt (tool frame, z out of the tool, tip at z = 0):
    a ring of radius r − chamfer at the tip, one of radius r a chamfer higher, and one of
    radius r at TIP_LENGTH, so the shaft meets the hole's rim on a smooth, obtuse edge."""
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack((np.cos(angles), np.sin(angles)), axis=1)
    tip = np.column_stack((ring * (tool.peg_radius - tool.chamfer), np.zeros(n)))
    shoulder = np.column_stack((ring * tool.peg_radius, -np.full(n, tool.chamfer)))
    shank = np.column_stack((ring * tool.peg_radius, -np.full(n, TIP_LENGTH)))
    return " ".join(f"{v:.9f}" for v in np.concatenate((tip, shoulder, shank)).ravel())


def arm_xml(tool: ToolGeometry) -> str:
    """The arm's <body> tree, to go under <worldbody>, and nothing else.

    Bodies: link1..link6, ft_sensor, gripper; sites: ft (sensor measuring face, in the
    gripper body), tcp (tool centre point: where the held bolt's tip is, in the gripper body).
    The bolt is a body of its own (`bolt_xml`), held by a weld (`grip_weld_xml`).
    """
    joint = 'damping="{d}" armature="{a}" range="{lo:.12f} {hi:.12f}" limited="true"'

    def j(i: int, axis: str) -> str:
        lo, hi = JOINT_LIMITS[i]
        attributes = joint.format(d=DAMPING[i], a=ARMATURE[i], lo=lo, hi=hi)
        return f'<joint name="{JOINT_NAMES[i]}" axis="{axis}" {attributes}/>'

    s_h, g_h = tool.sensor_height, tool.gripper_height
    finger_z = s_h + g_h + tool.finger_length / 2
    tcp = tool.flange_to_tcp
    return f"""
    <body name="base" pos="0 0 0">
      <geom name="base" type="cylinder" size="0.09 0.06" pos="0 0 0.06" class="link"/>
      <body name="link1" pos="0 0 0.12" gravcomp="1">
        {j(0, "0 0 1")}
        <geom type="cylinder" size="0.075 0.0875" pos="0 0 0.0875" mass="8" class="link"/>
        <body name="link2" pos="0 0 {BASE_HEIGHT - 0.12}" gravcomp="1">
          {j(1, "0 1 0")}
          <geom type="capsule" fromto="0 0 0 0 0 {UPPER_ARM}" size="0.06" mass="7" class="link"/>
          <body name="link3" pos="0 0 {UPPER_ARM}" gravcomp="1">
            {j(2, "0 1 0")}
            <geom type="capsule" fromto="0 0 0 0.20 0 0" size="0.05" mass="3.5" class="link"/>
            <body name="link4" pos="0.20 0 0" gravcomp="1">
              {j(3, "1 0 0")}
              <geom type="capsule" fromto="0 0 0 {FOREARM - 0.20} 0 0" size="0.04" mass="2"
                    class="link"/>
              <body name="link5" pos="{FOREARM - 0.20} 0 0" gravcomp="1">
                {j(4, "0 1 0")}
                <geom type="sphere" size="0.045" mass="1.2" class="link"/>
                <body name="link6" pos="{FLANGE} 0 0" zaxis="1 0 0" gravcomp="1">
                  {j(5, "0 0 1")}
                  <geom type="cylinder" size="0.035 0.01" pos="0 0 -0.01" mass="0.3"
                        class="link"/>
                  <body name="ft_sensor" pos="0 0 0" gravcomp="1">
                    <geom name="ft_sensor" type="cylinder" size="{tool.sensor_radius} {s_h / 2}"
                          pos="0 0 {s_h / 2}" mass="{tool.sensor_mass}" class="tool"
                          rgba="0.15 0.15 0.15 1"/>
                    <body name="gripper" pos="0 0 {s_h}" gravcomp="1">
                      <site name="ft" pos="0 0 0" size="0.005"/>
                      <geom name="gripper" type="box" size="0.03 0.045 {g_h / 2}"
                            pos="0 0 {g_h / 2}" mass="{tool.gripper_mass}" class="tool"/>
                      <geom name="finger_left" type="box"
                            size="0.008 0.006 {tool.finger_length / 2}"
                            pos="0 {tool.peg_radius + 0.006} {finger_z - s_h}"
                            mass="{tool.finger_mass}" class="finger"/>
                      <geom name="finger_right" type="box"
                            size="0.008 0.006 {tool.finger_length / 2}"
                            pos="0 {-tool.peg_radius - 0.006} {finger_z - s_h}"
                            mass="{tool.finger_mass}" class="finger"/>
                      <site name="tcp" pos="0 0 {tcp - s_h}" size="0.003"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>"""


#: Weld of the bolt to the gripper: the stiffest reference MuJoCo keeps stable at 1 ms steps
#: (time constant 2 steps, critically damped) and the largest impedance (0.9999), so that
#: under tens of N the bolt stays within 1e-6 m of the fingers.
GRIP_SOLREF = "0.002 1"
GRIP_SOLIMP = "0.9999 0.9999 0.001"


def bolt_xml(tool: ToolGeometry) -> str:
    """The bolt as a free <body> (to go under <worldbody>, after the arm, so that the arm's
    joints stay the first six of qpos and qvel).

    Body frame: origin at the centre of the tip face, z along the bolt away from the gripper
    (the tool frame while held); site bolt_tip there. Geoms peg (shaft) and peg_tip
    (chamfered tip), `peg_mass` in all, and the massless peg_collar. `SimCell.reset` puts
    the body in the fingers.
    """
    s_h, g_h = tool.sensor_height, tool.gripper_height
    tcp = tool.flange_to_tcp
    peg_top = s_h + g_h - 0.01  # 10 mm up into the gripper
    shaft_length = tcp - TIP_LENGTH - peg_top
    c = tool.collar_thickness
    return f"""
    <body name="bolt" pos="0 0 0">
      <freejoint name="bolt"/>
      <geom name="peg" type="cylinder" size="{tool.peg_radius} {shaft_length / 2}"
            pos="0 0 {peg_top - tcp + shaft_length / 2}" mass="{tool.peg_mass * 0.95}"
            class="peg"/>
      <geom name="peg_tip" type="mesh" mesh="peg_tip" mass="{tool.peg_mass * 0.05}"
            class="peg"/>
      <geom name="peg_collar" type="cylinder" size="{tool.collar_radius} {c / 2}"
            pos="0 0 {-tool.collar_height - c / 2}" mass="0" class="peg"/>
      <site name="bolt_tip" size="0.003"/>
    </body>"""


def grip_weld_xml(tool: ToolGeometry) -> str:
    """The <weld> (to go under <equality>) that holds the bolt in the gripper, its tip at the
    tcp site; `SimGripper` turns it off and on."""
    z = tool.flange_to_tcp - tool.sensor_height
    return (
        f'<weld name="grip" body1="gripper" body2="bolt" relpose="0 0 {z} 1 0 0 0" '
        f'solref="{GRIP_SOLREF}" solimp="{GRIP_SOLIMP}"/>'
    )


def actuators_xml() -> str:
    """Joint position servos, and a Cartesian spring-damper on the TCP towards the `target`
    site, in its frame (off until stiffness mode sets its gains; its control input is the
    target's velocity, so the damper acts on the velocity relative to the target)."""
    servos = "\n".join(
        f'<position name="servo_{name}" joint="{name}" kp="{SERVO_KP[i]}" kv="{SERVO_KV[i]}" '
        f'forcerange="{-TORQUE_LIMITS[i]} {TORQUE_LIMITS[i]}" ctrlrange="{lo:.12f} {hi:.12f}"/>'
        for i, (name, (lo, hi)) in enumerate(zip(JOINT_NAMES, JOINT_LIMITS, strict=True))
    )
    gears = (
        "1 0 0 0 0 0",
        "0 1 0 0 0 0",
        "0 0 1 0 0 0",
        "0 0 0 1 0 0",
        "0 0 0 0 1 0",
        "0 0 0 0 0 1",
    )
    springs = "\n".join(
        f'<general name="spring_{i}" site="tcp" refsite="target" gear="{gear}" '
        'gaintype="fixed" biastype="affine" gainprm="0" biasprm="0 0 0" ctrllimited="false"/>'
        for i, gear in enumerate(gears)
    )
    return servos + "\n" + springs
