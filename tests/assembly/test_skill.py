"""The skill: learned in the hole frame, goal T_base_hole · T_hole_tool, file round trip."""

import json

import numpy as np
import pytest

from hrca.assembly.skill import Skill
from hrca.errors import FileFormatError, InvalidInputError
from hrca.geometry import Pose, quat_exp, quat_rotate
from hrca.recording import read_demonstration


def test_the_skill_file_round_trips(skill, tmp_path):
    skill.save(tmp_path / "skill.json")
    again = Skill.load(tmp_path / "skill.json")
    assert again.T_hole_tool.distance(skill.T_hole_tool) == pytest.approx((0.0, 0.0), abs=1e-12)
    hole = Pose([0.5, 0.05, 0.12], quat_exp([0.0, 0.0, 0.2]))
    start = Pose([0.45, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0])
    a, b = skill.plan(start, hole, 0.0035), again.plan(start, hole, 0.0035)
    np.testing.assert_allclose(a.positions, b.positions, rtol=0, atol=1e-12)  # [m]


def test_a_broken_skill_file_says_what_is_wrong(tmp_path):
    (tmp_path / "bad.json").write_text('{"format": "hrca.skill", "version": 1}')
    with pytest.raises(FileFormatError, match="missing field"):
        Skill.load(tmp_path / "bad.json")


def test_the_plan_ends_at_the_hole_and_comes_down_its_axis(skill):
    """A hole turned 30° about z and tilted 10°: the plan ends at T_base_hole · T_hole_tool
    and its last 10 mm run along the hole's axis (the motion lives in the hole frame)."""
    hole = Pose([0.52, -0.04, 0.12], quat_exp([0.5 * np.radians(10), 0.0, np.radians(15)]))
    plan = skill.plan(Pose([0.45, 0.0, 0.3], [0.0, 1.0, 0.0, 0.0]), hole, 0.0035)
    assert plan.pose(len(plan) - 1).distance(skill.goal(hole))[0] < 1e-5
    axis = quat_rotate(hole.quaternion, [0.0, 0.0, 1.0])
    end = plan.positions[-1]
    before = plan.positions[np.flatnonzero(np.linalg.norm(plan.positions - end, axis=1) > 0.01)[-1]]
    direction = (end - before) / np.linalg.norm(end - before)
    assert np.degrees(np.arccos(-direction @ axis)) < 2.0


def test_an_incomplete_demonstration_is_refused_unless_allowed(tmp_path, write_demonstration):
    partial = write_demonstration(tmp_path / "demo.h5", complete=False)
    demo = read_demonstration(partial)
    with pytest.raises(InvalidInputError) as error:
        Skill.from_demonstration(demo, 20, {"file": str(partial)})
    message = str(error.value)
    assert f"the demonstration {partial} is incomplete (complete = 0" in message
    assert f"it holds {len(demo)} samples, 3.0 s" in message
    assert "allow_incomplete=True (hrca learn --allow-incomplete)" in message
    assert "\n" not in message
    skill = Skill.from_demonstration(demo, 20, allow_incomplete=True)
    assert skill.source["samples"] < len(demo)  # the rests are trimmed


def test_a_skill_is_never_saved_over_its_demonstration(tmp_path, write_demonstration):
    path = write_demonstration(tmp_path / "demo.h5")
    before = path.read_bytes()
    skill = Skill.from_demonstration(read_demonstration(path), 20, {"file": str(path)})
    (tmp_path / "link.json").symlink_to(path)
    for target in (path, tmp_path / "link.json", tmp_path / "." / "demo.h5"):
        with pytest.raises(InvalidInputError, match=r"is the demonstration .*demo\.h5 itself"):
            skill.save(target)
    assert path.read_bytes() == before
    skill.save(tmp_path / "skill.json")
    assert Skill.load(tmp_path / "skill.json").source["file"] == str(path)


@pytest.mark.parametrize(
    ("quaternion", "norm"), [([2.0, 0.0, 0.0, 0.0], "2"), ([0.0, 0.0, 0.0, 0.0], "0")]
)
def test_a_skill_file_with_a_non_unit_quaternion_is_refused(
    tmp_path, write_demonstration, quaternion, norm
):
    demo = read_demonstration(write_demonstration(tmp_path / "demo.h5"))
    document = Skill.from_demonstration(demo, 20).to_dict()
    document["T_hole_tool"]["quaternion_wxyz"] = quaternion
    (tmp_path / "skill.json").write_text(json.dumps(document))
    with pytest.raises(FileFormatError) as error:
        Skill.load(tmp_path / "skill.json")
    assert str(error.value) == (
        f"{tmp_path / 'skill.json'}: T_hole_tool.quaternion_wxyz must be a unit quaternion "
        f"(w, x, y, z), norm 1 ± 0.001; got {quaternion} with norm {norm}"
    )


def test_a_version_1_skill_file_is_still_read(skill, tmp_path):
    """Version 1 named the end pose T_hole_ee; it loads as the same skill."""
    document = skill.to_dict()
    document["version"] = 1
    document["T_hole_ee"] = document.pop("T_hole_tool")
    (tmp_path / "old.json").write_text(json.dumps(document))
    again = Skill.load(tmp_path / "old.json")
    assert again.T_hole_tool.distance(skill.T_hole_tool) == pytest.approx((0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("source", [[[]], "demo.h5", 3])
def test_a_skill_file_whose_source_is_no_object_is_refused(skill, tmp_path, source):
    # Found by tests/test_reader_properties.py: source [[]] raised ValueError from dict().
    path = tmp_path / "skill.json"
    path.write_text(json.dumps(skill.to_dict() | {"source": source}))
    with pytest.raises(FileFormatError, match=r"skill\.json: skill source must be a JSON object"):
        Skill.load(path)


def test_a_skill_file_with_a_decay_that_overflows_is_refused(skill, tmp_path):
    # Found by tests/test_reader_properties.py: RuntimeWarning (overflow in exp) on loading.
    document = skill.to_dict()
    document["dmp"]["orientation"]["settings"]["alpha_s"] = 355
    path = tmp_path / "skill.json"
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=r"skill\.json: alpha_s must be at most 100"):
        Skill.load(path)
