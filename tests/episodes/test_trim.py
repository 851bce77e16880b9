"""Trimming demonstrations recorded in the twin: the idle start and end found within 50 ms."""

import numpy as np
import pytest

from hrca.assembly.activity import find_activity
from hrca.assembly.skill import Skill
from hrca.cell.twin.teaching import teach_in_twin
from hrca.episodes.trim import TrimThresholds, auto_trim, time_trim
from hrca.errors import InvalidInputError
from hrca.geometry import quat_rotate
from hrca.recording import read_demonstration

IDLE = 1.0  # [s] the person's hands off after the start press and before the end press


@pytest.fixture(scope="module")
def taught(tmp_path_factory):
    """Two demonstrations of the same insertion (scene 0) by two simulated people, each with a
    second of idle at both ends: [(run, demonstration)]."""
    folder = tmp_path_factory.mktemp("idle")
    recorded = []
    for person in (100, 101):
        run = teach_in_twin(0, person, folder / f"{person}.h5", idle=(IDLE, IDLE))
        assert run.inserted
        recorded.append((run, read_demonstration(folder / f"{person}.h5")))
    return recorded


def _seated(demo):
    """When the bolt reached its final depth along the hole's axis to within 0.1 mm [s]."""
    axis = quat_rotate(demo.hole.quaternion, [0.0, 0.0, 1.0])
    depth = (demo.positions - demo.positions[-1]) @ axis
    return float(demo.times[np.argmax(np.abs(depth) < 1e-4)])


def test_trim_finds_the_motions_start_and_end_within_50_ms(taught):
    for run, demo in taught:
        trim = auto_trim(demo)
        taken = run.guided[0]  # the person takes the tool
        assert demo.times[0] + IDLE - 0.01 < taken  # a second idle before it
        assert abs(trim.start - taken) <= 0.05
        assert abs(trim.end - _seated(demo)) <= 0.05
        assert demo.times[-1] - trim.end > IDLE  # the idle end cut
        assert (trim.method, trim.thresholds["end_window_s"]) == ("auto", 0.2)


def test_the_margin_keeps_idle_time_at_both_ends(taught):
    _, demo = taught[0]
    plain = auto_trim(demo)
    wide = auto_trim(demo, TrimThresholds(margin=0.25))
    assert wide.start == pytest.approx(plain.start - 0.25)
    assert wide.end == pytest.approx(plain.end + 0.25)


def test_a_trim_by_time_and_its_refusals(taught):
    _, demo = taught[0]
    trim = time_trim(demo, 0.5, 2.0)
    assert (trim.start, trim.end) == pytest.approx((demo.times[0] + 0.5, demo.times[0] + 2.0))
    assert time_trim(demo, None, None).end == demo.times[-1]
    for start, end in ((2.0, 1.0), (-1.0, 2.0), (0.0, 1e3)):
        with pytest.raises(InvalidInputError, match="within the recording"):
            time_trim(demo, start, end)


def test_a_recording_that_never_moves_cannot_be_trimmed():
    times = np.arange(100) * 0.004
    with pytest.raises(InvalidInputError, match="never moves or is pushed"):
        find_activity(times, np.zeros((100, 3)), np.zeros((100, 6)))
    with pytest.raises(InvalidInputError, match="speed_threshold must be > 0"):
        find_activity(times, np.zeros((100, 3)), speed_threshold=0.0)


def test_a_short_knock_is_not_activity():
    times = np.arange(1000) * 0.004
    positions = np.zeros((1000, 3))
    positions[600:, 0] = np.linspace(0.0, 0.05, 400)  # moves from 2.4 s on
    wrench = np.zeros((1000, 6))
    wrench[100:103, 2] = 30.0  # a knock of 12 ms at 0.4 s
    activity = find_activity(times, positions, wrench, min_active=0.02)
    assert activity.start == pytest.approx(times[600])
    assert find_activity(times, positions, wrench).start == pytest.approx(times[100])


def test_several_demonstrations_make_one_skill_with_their_spread(taught):
    demos = [auto_trim_applied(demo) for _, demo in taught]
    skill = Skill.from_demonstrations(demos)
    source = skill.source
    assert source["demonstrations"] == 2
    assert 0.0 < source["spread_mm"]["mean"] < source["spread_mm"]["max"] < 5.0
    assert source["end_spread_mm"] < 1.0
    single = [Skill.from_demonstration(d) for d in demos]
    # The mean's goal lies between the two demonstrations' (in the hole frame), within 1 mm.
    ends = np.array([s.T_hole_tool.position for s in single])
    np.testing.assert_allclose(skill.T_hole_tool.position, ends.mean(axis=0), atol=1e-3)
    assert (
        min(s.dmp.tau for s in single) - 0.05
        <= skill.dmp.tau
        <= max(s.dmp.tau for s in single) + 0.05
    )


def test_demonstrations_of_different_insertions_are_refused(taught):
    from dataclasses import replace

    from hrca.geometry import Pose

    _, demo = taught[0]
    moved = replace(demo, hole=demo.hole @ Pose([0.02, 0.0, 0.0]))  # another hole, 20 mm off
    with pytest.raises(InvalidInputError, match="not demonstrations of the same insertion"):
        Skill.from_demonstrations([demo, moved])
    with pytest.raises(InvalidInputError, match="got none"):
        Skill.from_demonstrations([])


def auto_trim_applied(demo):
    from hrca.episodes.dataset import cut

    trim = auto_trim(demo)
    return cut(demo, trim.start, trim.end)
