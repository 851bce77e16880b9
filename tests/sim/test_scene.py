"""Scenes from seeds: reproducible, varied, and the ground truth agrees with the model."""

import mujoco
import numpy as np
import pytest

from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.sim.cell import SimCell
from hrca.sim.robot import SimRobot
from hrca.sim.scene import BarGeometry, PlacementRanges, sample_scene


def test_same_seed_same_scene_and_same_result():
    runs = []
    for _ in range(2):
        cell = SimCell.from_seed(5)
        with SimRobot(cell) as robot:
            start = robot.state().tool
            for k in range(200):
                state = robot.command(start @ Pose([0.0, 0.0, 0.0002 * k]))
        runs.append((cell.scene, state))
    (scene_a, state_a), (scene_b, state_b) = runs
    assert scene_a.T_base_bar.distance(scene_b.T_base_bar) == (0.0, 0.0)
    assert scene_a.target_hole == scene_b.target_hole
    assert np.array_equal(state_a.joints, state_b.joints)


def test_different_seeds_place_the_bar_differently():
    placements = [sample_scene(seed).T_base_bar.position for seed in range(10)]
    assert len({tuple(np.round(p, 6)) for p in placements}) == 10
    ranges = PlacementRanges()
    for seed in range(50):
        scene = sample_scene(seed, ranges)
        centre = scene.T_base_fixture().position
        assert ranges.x[0] <= centre[0] <= ranges.x[1]
        assert ranges.y[0] <= centre[1] <= ranges.y[1]
        assert 0 <= scene.target_hole < scene.bar.n_holes


def test_ground_truth_holes_are_where_the_model_has_them():
    cell = SimCell.from_seed(7)
    model, data = cell.model, cell.data
    for index, hole in enumerate(cell.scene.hole_poses()):
        ring = [data.geom_xpos[model.geom(f"hole{index}_ring{k}").id] for k in range(24)]
        centre = np.mean(ring, axis=0)
        # The ring's geoms sit half a thickness below the opening.
        expected = hole.transform([0.0, 0.0, -cell.scene.bar.thickness / 2])
        assert centre == pytest.approx(expected, abs=1e-9)
        inner = [np.linalg.norm(p - centre) for p in ring]
        assert np.allclose(inner, inner[0])


def test_clearance_sets_the_hole_size():
    tight = SimCell(sample_scene(0, bar=BarGeometry(clearance=0.0002)))
    model, data = tight.model, tight.data
    box = model.geom("hole0_ring0").id
    centre = np.mean([data.geom_xpos[model.geom(f"hole0_ring{k}").id] for k in range(24)], axis=0)
    inner_face = np.linalg.norm(data.geom_xpos[box] - centre) - model.geom_size[box][0]
    assert inner_face == pytest.approx(0.004 + 0.0001, abs=1e-9)
    with pytest.raises(InvalidInputError, match="clearance"):
        BarGeometry(clearance=-0.001)
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "d435") >= 0
