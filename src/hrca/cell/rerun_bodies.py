"""Bodies of a MuJoCo model as rerun entities (the twin's model is built in code, not read
from an MJCF file: its compiled geoms are logged directly): each body's geoms once, static,
in the body's frame, and the bodies' poses over time, either from the arm's joint angles
through the model's own kinematics (`mj_kinematics` on an `MjData` of its own, so the real
cell's joints draw the same arm) or from a live `MjData` (the twin's ground truth).

Boxes, spheres, ellipsoids, capsules, cylinders and meshes are drawn; planes and height
fields are not (the table). Quaternions are converted to rerun's (x, y, z, w) by `xyzw`.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

import hrca.sim  # noqa: F401  (chooses MuJoCo's GL backend: before mujoco is imported)
from hrca.cell.rerun_layout import xyzw
from hrca.geometry import Pose, quat_rotate
from hrca.sim.arm import JOINT_NAMES
from hrca.sim.arm_kinematics import ArmKinematics

# isort: off
import mujoco  # after hrca.sim, which chooses its GL backend

# isort: on

_GEOM = mujoco.mjtGeom


def arm_bodies(model: mujoco.MjModel) -> tuple[str, ...]:
    """The names of the arm's bodies in `model`: body "base" and every body below it (the
    links, the F/T sensor and the gripper; not the free bolt)."""
    base = model.body("base").id
    return tuple(model.body(b).name for b in range(model.nbody) if model.body_rootid[b] == base)


def site_in_site(model: mujoco.MjModel, frame: str, site: str) -> Pose:
    """The pose of site `site` in the frame of site `frame` (``T_frame_site``), at the model's
    reference configuration (constant where both are on one body, e.g. the F/T sensor's
    site ft in the tool's site tcp: ``T_tool_sensor``)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    poses = []
    for name in (frame, site):
        quaternion = np.empty(4)
        mujoco.mju_mat2Quat(quaternion, data.site(name).xmat)
        poses.append(Pose(data.site(name).xpos.copy(), quaternion))
    return poses[0].inverse() @ poses[1]


class ModelBodies:
    """Bodies `names` of `model`, for a rerun record.

    Parameters
    ----------
    model : mujoco.MjModel
        A model whose first six qpos are the arm's joints (JOINT_NAMES), as the twin's.
    names : sequence of str
        The bodies.
    """

    def __init__(self, model: mujoco.MjModel, names: Sequence[str]) -> None:
        self.model, self.names = model, tuple(names)
        self.ids = np.array([model.body(name).id for name in self.names], dtype=int)
        self._kinematics = ArmKinematics(model)

    def log_geoms(self, recording: Any, rerun: ModuleType, root: str) -> None:
        """Log every body's geoms, static, at ``root/<body>/<kind>`` in the body's frame."""
        for body, name in zip(self.ids, self.names, strict=True):
            for kind, archetype in self._shapes(rerun, int(body)):
                recording.log(f"{root}/{name}/{kind}", archetype, static=True)

    def poses_from_joints(self, joints: NDArray) -> tuple[NDArray, NDArray]:
        """Body poses in the base frame for arm joint angles `joints` (N, 6) [rad]: positions
        (N, B, 3) [m] and quaternions (N, B, 4) (w, x, y, z)."""
        joints = np.asarray(joints, dtype=np.float64).reshape(-1, len(JOINT_NAMES))
        positions = np.empty((len(joints), len(self.ids), 3))
        quaternions = np.empty((len(joints), len(self.ids), 4))
        for k, q in enumerate(joints):
            positions[k], quaternions[k] = self.poses_in(self._kinematics.at(q))
        return positions, quaternions

    def poses_in(self, data: mujoco.MjData) -> tuple[NDArray, NDArray]:
        """Body poses in the base frame as `data` has them (after its kinematics): positions
        (B, 3) [m] and quaternions (B, 4) (w, x, y, z), copies."""
        return data.xpos[self.ids].copy(), data.xquat[self.ids].copy()

    def _shapes(self, rerun: ModuleType, body: int) -> Iterator[tuple[str, Any]]:
        """(kind, archetype) of the drawable geoms of `body`, one batch per primitive type
        and one Mesh3D per mesh geom, in the body's frame."""
        m = self.model
        geoms = np.flatnonzero(m.geom_bodyid == body)
        solid = rerun.components.FillMode.Solid
        colours = {g: _colour(m, g) for g in geoms}

        def of(kind: int) -> NDArray:
            return np.array([g for g in geoms if m.geom_type[g] == kind], dtype=int)

        boxes = of(_GEOM.mjGEOM_BOX)
        if boxes.size:
            yield (
                "boxes",
                rerun.Boxes3D(
                    centers=m.geom_pos[boxes],
                    half_sizes=m.geom_size[boxes],
                    quaternions=xyzw(m.geom_quat[boxes]),
                    colors=[colours[g] for g in boxes],
                    fill_mode=solid,
                ),
            )
        spheres, ellipsoids = of(_GEOM.mjGEOM_SPHERE), of(_GEOM.mjGEOM_ELLIPSOID)
        if spheres.size or ellipsoids.size:
            both = np.concatenate((spheres, ellipsoids))
            half_sizes = np.concatenate(
                (np.repeat(m.geom_size[spheres, :1], 3, axis=1), m.geom_size[ellipsoids])
            )
            yield (
                "ellipsoids",
                rerun.Ellipsoids3D(
                    centers=m.geom_pos[both],
                    half_sizes=half_sizes,
                    quaternions=xyzw(m.geom_quat[both]),
                    colors=[colours[g] for g in both],
                    fill_mode=solid,
                ),
            )
        capsules = of(_GEOM.mjGEOM_CAPSULE)
        if capsules.size:
            # MuJoCo: centred, half-length size[1] along the geom's z; rerun: from the
            # translation along +z for the length.
            half = m.geom_size[capsules, 1]
            axes = quat_rotate(m.geom_quat[capsules], np.array([0.0, 0.0, 1.0]))
            yield (
                "capsules",
                rerun.Capsules3D(
                    lengths=2.0 * half,
                    radii=m.geom_size[capsules, 0],
                    translations=m.geom_pos[capsules] - half[:, None] * axes,
                    quaternions=xyzw(m.geom_quat[capsules]),
                    colors=[colours[g] for g in capsules],
                    fill_mode=solid,
                ),
            )
        cylinders = of(_GEOM.mjGEOM_CYLINDER)
        if cylinders.size:
            yield (
                "cylinders",
                rerun.Cylinders3D(
                    lengths=2.0 * m.geom_size[cylinders, 1],
                    radii=m.geom_size[cylinders, 0],
                    centers=m.geom_pos[cylinders],
                    quaternions=xyzw(m.geom_quat[cylinders]),
                    colors=[colours[g] for g in cylinders],
                    fill_mode=solid,
                ),
            )
        for g in of(_GEOM.mjGEOM_MESH):
            mesh = m.geom_dataid[g]
            start, count = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
            faces = m.mesh_face[m.mesh_faceadr[mesh] : m.mesh_faceadr[mesh] + m.mesh_facenum[mesh]]
            pose = Pose(m.geom_pos[g], m.geom_quat[g])
            yield (
                f"mesh_{g}",
                rerun.Mesh3D(
                    vertex_positions=pose.transform(m.mesh_vert[start : start + count]),
                    triangle_indices=faces,
                    albedo_factor=colours[g],
                ),
            )


def _colour(model: mujoco.MjModel, geom: int) -> NDArray:
    """RGBA (4,) uint8 of `geom`: its material's where it has one, else its own."""
    material = model.geom_matid[geom]
    rgba = model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]
    return np.round(255.0 * np.clip(rgba, 0.0, 1.0)).astype(np.uint8)
