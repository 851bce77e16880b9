"""The skill: learned in the hole frame, goal T_base_hole · T_hole_ee, file round trip."""

import numpy as np
import pytest

from hrca.assembly.skill import Skill
from hrca.errors import FileFormatError
from hrca.geometry import Pose, quat_exp, quat_rotate


def test_the_skill_file_round_trips(skill, tmp_path):
    skill.save(tmp_path / "skill.json")
    again = Skill.load(tmp_path / "skill.json")
    assert again.T_hole_ee.distance(skill.T_hole_ee) == pytest.approx((0.0, 0.0), abs=1e-12)
    hole = Pose([0.5, 0.05, 0.12], quat_exp([0.0, 0.0, 0.2]))
    start = Pose([0.45, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0])
    a, b = skill.plan(start, hole, 0.0035), again.plan(start, hole, 0.0035)
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-12)  # [m]


def test_a_broken_skill_file_says_what_is_wrong(tmp_path):
    (tmp_path / "bad.json").write_text('{"format": "hrca.skill", "version": 1}')
    with pytest.raises(FileFormatError, match="missing field"):
        Skill.load(tmp_path / "bad.json")


def test_the_plan_ends_at_the_hole_and_comes_down_its_axis(skill):
    """A hole turned 30° about z and tilted 10°: the plan ends at T_base_hole · T_hole_ee
    and its last 10 mm run along the hole's axis (the motion lives in the hole frame)."""
    hole = Pose([0.52, -0.04, 0.12], quat_exp([0.5 * np.radians(10), 0.0, np.radians(15)]))
    plan = skill.plan(Pose([0.45, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0]), hole, 0.0035)
    assert plan.pose(len(plan) - 1).distance(skill.goal(hole))[0] < 1e-5
    axis = quat_rotate(hole.quaternion, [0.0, 0.0, 1.0])
    end = plan.positions[-1]
    before = plan.positions[np.flatnonzero(np.linalg.norm(plan.positions - end, axis=1) > 0.01)[-1]]
    direction = (end - before) / np.linalg.norm(end - before)
    assert np.degrees(np.arccos(-direction @ axis)) < 2.0
