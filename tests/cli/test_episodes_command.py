"""`hrca episodes` and `hrca learn DATASET:...` on the command line."""

import json

import h5py
import numpy as np
import pyarrow.parquet as pq
from typer.testing import CliRunner

from hrca.cli import app
from hrca.episodes.camera_recording import read_camera_recording
from hrca.episodes.dataset import EpisodeDataset

runner = CliRunner()


def _ok(*arguments):
    result = runner.invoke(app, [str(a) for a in arguments])
    assert result.exit_code == 0, result.output
    return result.output


def test_record_trim_show_learn_replay_and_export_in_the_twin(tmp_path):
    data = tmp_path / "data"
    out = _ok("episodes", "record", data, "--idle", "0.5", "--camera-rate", "2")
    assert "Episode 0: complete" in out
    _ok("episodes", "record", data, "--person", "101", "--camera-rate", "0")
    (first, second) = EpisodeDataset(data).episodes()
    assert first.success is True
    assert "twin" in first.calibration["tool_used"]["source"]  # recorded with the episode
    assert first.demonstration().calibration == first.calibration
    assert first.camera_file is not None
    assert second.camera_file is None
    frames = read_camera_recording(first.camera_file)
    assert 0.3 < np.median(np.diff(frames.times)) < 0.7  # 2 Hz of the twin's clock
    assert frames.times[0] >= first.demonstration().times[0]

    out = _ok("episodes", "trim", data, "0")
    assert "cut 0.5" in out  # the half second of idle at the start
    assert EpisodeDataset(data).episode(0).trim.method == "auto"
    out = _ok("episodes", "show", data, "0")
    assert "kept" in out
    assert (data / "episode_0000.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    listed = _ok("episodes", "list", data)
    assert "2 episodes" in listed

    out = _ok("learn", f"{data}:all", "--out", tmp_path / "skill.json")
    assert "Learned from 2 demonstrations" in out
    skill = json.loads((tmp_path / "skill.json").read_text())
    assert skill["source"]["episodes"] == [f"{data}:0", f"{data}:1"]

    out = _ok("replay", f"{data}:0")
    assert "Replayed at speed fraction 1" in out

    # Only episode 0 has a camera: the LeRobot export takes all or none, so episode 1 alone.
    _ok("episodes", "export", data, "--out", tmp_path / "lerobot", "--episodes", "1")
    info = json.loads((tmp_path / "lerobot" / "meta" / "info.json").read_text())
    assert (info["codebase_version"], info["total_episodes"]) == ("v3.0", 1)
    table = pq.read_table(tmp_path / "lerobot" / "data" / "chunk-000" / "file-000.parquet")
    trimmed = EpisodeDataset(data).episode(1).demonstration()
    assert table.num_rows == info["total_frames"] > 0
    _ok(
        "episodes",
        "export",
        data,
        "--format",
        "robomimic",
        "--out",
        tmp_path / "r.hdf5",
        "--episodes",
        "0",
    )
    with h5py.File(tmp_path / "r.hdf5") as f:
        assert f["data"].attrs["total"] == f["data/demo_0"].attrs["num_samples"]
        assert f["data/demo_0/obs/camera_image"].shape[0] == f["data"].attrs["total"]
    out = _ok("episodes", "export", data, "--format", "mcap", "--out", tmp_path / "all.mcap")
    assert "Exported 2 episodes" in out
    assert len(trimmed) > 0


def test_delete_rerecord_and_refusals(tmp_path, write_demonstration):
    data = tmp_path / "data"
    source = write_demonstration(tmp_path / "demo.h5")
    for _ in range(3):
        _ok("episodes", "add", data, source)
    _ok("episodes", "delete", data, "1", "--yes")
    assert [e.index for e in EpisodeDataset(data).episodes()] == [0, 2]
    result = runner.invoke(app, ["episodes", "delete", str(data), "7", "--yes"])
    assert result.exit_code == 1
    assert "no episode 7" in result.output
    result = runner.invoke(app, ["episodes", "list", str(tmp_path / "nothing")])
    assert result.exit_code == 1
    assert "not a dataset of episodes" in result.output
    result = runner.invoke(app, ["episodes", "trim", str(data), "0", "--start", "5", "--end", "1"])
    assert result.exit_code == 1
    assert "within the recording" in result.output
    result = runner.invoke(
        app, ["episodes", "export", str(data), "--format", "csv", "--out", str(tmp_path / "x")]
    )
    assert result.exit_code == 1
    assert "--format must be one of" in result.output
