"""The dataset of episodes: its index, numbering, and the state a crash leaves."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from hrca.episodes.dataset import EpisodeDataset, EpisodeNotFoundError, Trim
from hrca.episodes.reference import is_reference, resolve
from hrca.errors import FileFormatError, InvalidInputError
from hrca.recording import read_demonstration


def _record(dataset, write_demonstration, complete=True):
    """A new demonstration episode holding the standard synthetic motion."""
    with dataset.recording() as take:
        write_demonstration(take.demonstration, complete=complete)
    return dataset.episode(take.index)


def _index(folder):
    return json.loads((folder / "index.json").read_text())


def test_episodes_are_numbered_in_order_and_numbers_are_never_given_again(
    tmp_path, write_demonstration
):
    dataset = EpisodeDataset(tmp_path / "d", create=True)
    numbers = [_record(dataset, write_demonstration).index for _ in range(3)]
    assert numbers == [0, 1, 2]
    dataset.delete(1)
    assert [e.index for e in dataset.episodes()] == [0, 2]
    assert not (tmp_path / "d" / "episode_0001.h5").exists()
    assert _record(dataset, write_demonstration).index == 3
    episode = dataset.episode(0)
    assert (episode.status, episode.samples) == ("complete", 858)
    assert episode.duration_s == pytest.approx(857 * 0.0035, abs=1e-9)
    with pytest.raises(EpisodeNotFoundError, match=r"no episode 1 .*\[0, 2, 3\]"):
        dataset.episode(1)
    # A second opening sees the same index.
    assert [e.index for e in EpisodeDataset(tmp_path / "d").episodes()] == [0, 2, 3]


def test_an_unfinished_recording_is_an_incomplete_episode(tmp_path, write_demonstration):
    dataset = EpisodeDataset(tmp_path, create=True)

    def fail():
        with dataset.recording() as take:
            write_demonstration(take.demonstration, complete=False)
            raise RuntimeError("the session failed")

    with pytest.raises(RuntimeError):
        fail()
    episode = dataset.episode(0)
    assert episode.status == "incomplete"
    assert episode.file.name == "episode_0000.h5.partial"
    assert len(episode.demonstration()) == episode.samples > 0


def test_a_recording_that_never_wrote_is_dropped(tmp_path):
    dataset = EpisodeDataset(tmp_path, create=True)
    with dataset.recording():
        pass
    assert dataset.episodes() == []
    assert _index(tmp_path)["next_index"] == 1


def test_trim_cuts_the_samples_read_and_keeps_them_in_the_file(tmp_path, write_demonstration):
    dataset = EpisodeDataset(tmp_path, create=True)
    episode = _record(dataset, write_demonstration)
    full = episode.demonstration()
    start, end = full.times[100], full.times[700]
    dataset.set_trim(0, Trim(start, end, "time"))
    cut = dataset.episode(0).demonstration()
    assert len(cut) == 601
    np.testing.assert_array_equal(cut.positions, full.positions[100:701])  # stored values
    assert len(read_demonstration(episode.file)) == 858
    assert len(dataset.episode(0).demonstration(trimmed=False)) == 858
    with pytest.raises(InvalidInputError, match="keeps 1 samples"):
        dataset.set_trim(0, Trim(start, start + 0.001, "time"))
    dataset.set_trim(0, None)
    assert len(dataset.episode(0).demonstration()) == 858


def test_rerecording_replaces_the_take_and_keeps_its_number(tmp_path, write_demonstration):
    dataset = EpisodeDataset(tmp_path, create=True)
    _record(dataset, write_demonstration)
    _record(dataset, write_demonstration)
    dataset.set_trim(0, Trim(0.2, 2.0, "time"))
    with dataset.rerecording(0) as take:
        write_demonstration(take.demonstration, rest=0.2)
    assert take.replaced
    episode = dataset.episode(0)
    assert (episode.samples, episode.trim) == (572 + 2 * 57, None)
    assert [e.index for e in dataset.episodes()] == [0, 1]
    assert sorted(p.name for p in tmp_path.glob("episode_*")) == [
        "episode_0000.h5",
        "episode_0001.h5",
    ]


def test_an_unfinished_rerecording_keeps_the_old_take_and_the_new_one_apart(
    tmp_path, write_demonstration
):
    dataset = EpisodeDataset(tmp_path, create=True)
    _record(dataset, write_demonstration)
    takes = []

    def fail():
        with dataset.rerecording(0) as take:
            takes.append(take)
            write_demonstration(take.demonstration, complete=False, rest=0.2)
            raise RuntimeError("the person walked away")

    with pytest.raises(RuntimeError):
        fail()
    assert takes[0].replaced is False
    old, new = dataset.episodes()
    assert (old.index, old.status, old.samples) == (0, "complete", 858)
    assert (new.index, new.status) == (1, "incomplete")
    assert new.samples > 0
    assert "re-recording of episode 0" in new.notes
    assert len(new.demonstration()) == new.samples


def _run(script):
    """Run `script` in a child Python process; returns it."""
    code = textwrap.dedent(script)
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST")}
    return subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, env=env
    )


_WRITER = """
    import os, sys, time
    import numpy as np
    from hrca.episodes.dataset import EpisodeDataset
    from hrca.geometry import Pose
    from hrca.recording import DemonstrationWriter

    def writer(path):
        return DemonstrationWriter(
            path, robot="r", controller="ktc", gains={}, T_tool_sensor=Pose(),
            sensor_frame="ft", flush_every=50, T_base_hole=Pose())

    def append(w, n, x=0.0):
        for i in range(n):
            pose = Pose([0.4 + x + 1e-4 * i, 0.0, 0.3])
            w.append(0.0035 * i, pose, np.zeros(6), np.zeros(6), np.zeros(6), pose)
"""


def test_a_kill_during_recording_loses_at_most_one_flush_interval(tmp_path):
    child = _run(
        _WRITER
        + f"""
    dataset = EpisodeDataset({str(tmp_path)!r}, create=True)
    with dataset.recording() as take:
        w = writer(take.demonstration)
        append(w, 1234)
        print(w.n_samples, flush=True)
        time.sleep(60)
    """
    )
    appended = int(child.stdout.readline())
    time.sleep(0.5)  # the writer hands its last full block to the disk
    child.send_signal(signal.SIGKILL)
    child.wait()
    assert _index(tmp_path)["episodes"][0]["status"] == "recording"  # as the kill left it
    episode = EpisodeDataset(tmp_path).episode(0)
    assert episode.status == "incomplete"
    assert 0 <= appended - episode.samples < 50  # one flush interval
    demo = episode.demonstration()
    np.testing.assert_allclose(demo.positions[:, 0], 0.4 + 1e-4 * np.arange(len(demo)), atol=1e-12)


def test_a_crash_mid_delete_is_finished_on_the_next_opening(tmp_path, write_demonstration):
    dataset = EpisodeDataset(tmp_path, create=True)
    for _ in range(2):
        _record(dataset, write_demonstration)
    child = _run(
        f"""
    import os
    from hrca.episodes import dataset as module
    remove = module.EpisodeDataset._remove_files

    def die_halfway(self, entry):  # the file gone, the index not yet written again
        remove(self, entry)
        os._exit(9)

    module.EpisodeDataset._remove_files = die_halfway
    module.EpisodeDataset({str(tmp_path)!r}).delete(0)
    """
    )
    assert child.wait() == 9
    assert [e["status"] for e in _index(tmp_path)["episodes"]] == ["deleting", "complete"]
    assert [e.index for e in EpisodeDataset(tmp_path).episodes()] == [1]
    assert _index(tmp_path)["next_index"] == 2


def test_a_crash_mid_rerecording_keeps_the_old_take(tmp_path):
    child = _run(
        _WRITER
        + f"""
    dataset = EpisodeDataset({str(tmp_path)!r}, create=True)
    with dataset.recording() as take:
        w = writer(take.demonstration)
        append(w, 300)
        w.close()
    with dataset.rerecording(0) as take:
        w = writer(take.demonstration)
        append(w, 120, x=0.1)
        w.flush()
        os._exit(9)
    """
    )
    assert child.wait() == 9
    old, new = EpisodeDataset(tmp_path).episodes()
    assert (old.index, old.status, old.samples) == (0, "complete", 300)
    assert old.demonstration().positions[0, 0] == 0.4  # a stored value
    assert (new.index, new.status, new.samples) == (1, "incomplete", 120)
    assert "pending" not in json.dumps(_index(tmp_path))


def test_a_crash_after_the_new_take_is_complete_swaps_it_in(tmp_path):
    child = _run(
        _WRITER
        + f"""
    dataset = EpisodeDataset({str(tmp_path)!r}, create=True)
    with dataset.recording() as take:
        w = writer(take.demonstration)
        append(w, 300)
        w.close()
    with dataset.rerecording(0) as take:
        w = writer(take.demonstration)
        append(w, 120, x=0.1)
        w.close()
        os._exit(9)
    """
    )
    assert child.wait() == 9
    (episode,) = EpisodeDataset(tmp_path).episodes()
    assert (episode.index, episode.status, episode.samples) == (0, "complete", 120)
    assert episode.demonstration().positions[0, 0] == 0.5  # the new take's stored value
    assert sorted(p.name for p in tmp_path.glob("episode_*")) == ["episode_0000.h5"]


def test_a_recording_under_way_in_another_live_process_is_left_alone(tmp_path):
    child = _run(
        _WRITER
        + f"""
    dataset = EpisodeDataset({str(tmp_path)!r}, create=True)
    with dataset.recording() as take:
        w = writer(take.demonstration)
        append(w, 100)
        print("recording", flush=True)
        time.sleep(60)
    """
    )
    try:
        assert child.stdout.readline().strip() == "recording"
        (episode,) = EpisodeDataset(tmp_path).episodes()
        assert episode.status == "recording"
        with pytest.raises(InvalidInputError, match="being recorded"):
            EpisodeDataset(tmp_path).delete(0)
    finally:
        child.kill()
        child.wait()
    assert EpisodeDataset(tmp_path).episode(0).status == "incomplete"


def test_adding_files_and_runs(tmp_path, write_demonstration):
    source = write_demonstration(tmp_path / "demo.h5")
    run = tmp_path / "run_0"
    run.mkdir()
    (run / "run.json").write_text(json.dumps({"format": "hrca.assembly.run", "success": True}))
    dataset = EpisodeDataset(tmp_path / "d", create=True)
    assert dataset.add_demonstration(source, "task A").task == "task A"
    episode = dataset.add_run(run)
    assert (episode.kind, episode.success, episode.status) == ("assembly", True, "complete")
    assert (episode.path / "run.json").exists()
    with pytest.raises(InvalidInputError, match="assembly run"):
        episode.demonstration()
    (tmp_path / "not_a_run").mkdir()
    (tmp_path / "not_a_run" / "run.json").write_text('{"format": "other"}')
    with pytest.raises(FileFormatError, match="not an assembly run"):
        dataset.add_run(tmp_path / "not_a_run")
    (tmp_path / "junk.h5").write_bytes(b"junk")
    with pytest.raises(FileFormatError):
        dataset.add_demonstration(tmp_path / "junk.h5")
    assert [e.index for e in dataset.episodes()] == [0, 1]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="other"), "format 'other'"),
        (lambda d: d["episodes"].append(dict(d["episodes"][0])), "appears twice"),
        (lambda d: d["episodes"][0].update(path="../../etc/passwd"), "inside the dataset"),
        (lambda d: d["episodes"][0].update(kind="video"), "kind must be one of"),
        (lambda d: d["episodes"][0].update(index=7), "not below next_index"),
        (lambda d: d["episodes"][0].pop("task"), "lacks the field 'task'"),
        (
            lambda d: d["episodes"][0].update(trim={"start_s": 2, "end_s": 1, "method": "x"}),
            "end after",
        ),
    ],
)
def test_a_broken_index_is_refused_naming_what_is_wrong(
    tmp_path, write_demonstration, change, message
):
    _record(EpisodeDataset(tmp_path, create=True), write_demonstration)
    document = _index(tmp_path)
    change(document)
    (tmp_path / "index.json").write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=message):
        EpisodeDataset(tmp_path)


def test_a_folder_without_an_index_is_no_dataset(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a dataset of episodes"):
        EpisodeDataset(tmp_path)


def test_references_name_episodes(tmp_path, write_demonstration):
    dataset = EpisodeDataset(tmp_path, create=True)
    for _ in range(4):
        _record(dataset, write_demonstration)
    dataset.delete(2)
    assert is_reference(f"{tmp_path}:1")
    assert not is_reference(str(tmp_path / "episode_0000.h5"))
    for spec, numbers in (("all", [0, 1, 3]), ("last", [3]), ("3,0", [3, 0]), ("0-1", [0, 1])):
        assert [e.index for e in resolve(f"{tmp_path}:{spec}")[1]] == numbers
    with pytest.raises(EpisodeNotFoundError, match="no episode 2"):
        resolve(f"{tmp_path}:1-3")
    for bad in ("x", "2-1", "-1"):
        with pytest.raises(InvalidInputError):
            resolve(f"{tmp_path}:{bad}")
