"""The LeRobot v3.0 export, read back with pyarrow and PyAV only, and checked against the
dataset schema of lerobot's own source (lerobot itself does not install on Python 3.11)."""

import json
import math

import av
import h5py
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from numpy.testing import assert_allclose

from hrca.episodes.export_episode import ExportEpisode
from hrca.episodes.lerobot import export_lerobot
from hrca.episodes.synthetic import write_synthetic_episode
from hrca.errors import InvalidInputError

FPS = 30
DURATIONS = (1.0, 1.3, 0.8)
TASKS = ("insert the bolt into the hole", "insert the bolt into the hole", "insert the pin")

# -- The v3.0 schema, transcribed from lerobot's source (huggingface/lerobot at commit
# 7427f31801f944f5ec9ce53cda02862ce7d1638b), not from hrca's writer:
# src/lerobot/utils/constants.py, DEFAULT_FEATURES:
LEROBOT_DEFAULT_FEATURES = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}
# src/lerobot/datasets/utils.py, class DatasetInfo (the fields of meta/info.json; from_dict
# warns about any other key) and the path templates DEFAULT_DATA_PATH / DEFAULT_VIDEO_PATH:
LEROBOT_INFO_FIELDS = {
    "codebase_version": str,
    "fps": int,
    "features": dict,
    "total_episodes": int,
    "total_frames": int,
    "total_tasks": int,
    "chunks_size": int,
    "data_files_size_in_mb": int,
    "video_files_size_in_mb": int,
    "data_path": str,
    "video_path": (str, type(None)),
    "robot_type": (str, type(None)),
    "splits": dict,
}
LEROBOT_DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
LEROBOT_VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
LEROBOT_EPISODES_PATH = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
# src/lerobot/datasets/dataset_metadata.py (save_episode, _save_episode_metadata) and
# dataset_writer.py (_save_episode_data, _save_episode_video): the episode table's columns.
LEROBOT_EPISODE_COLUMNS = (
    "episode_index",
    "tasks",
    "length",
    "data/chunk_index",
    "data/file_index",
    "dataset_from_index",
    "dataset_to_index",
    "meta/episodes/chunk_index",
    "meta/episodes/file_index",
)
LEROBOT_VIDEO_COLUMNS = ("chunk_index", "file_index", "from_timestamp", "to_timestamp")
# src/lerobot/datasets/compute_stats.py, RunningQuantileStats.get_statistics with
# DEFAULT_QUANTILES [0.01, 0.10, 0.50, 0.90, 0.99]:
LEROBOT_STATS = ("min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99")
# src/lerobot/datasets/video_utils.py, get_video_info (stream-derived keys):
LEROBOT_VIDEO_INFO = (
    "video.height",
    "video.width",
    "video.codec",
    "video.pix_fmt",
    "video.fps",
    "video.channels",
    "is_depth_map",
    "has_audio",
)


def lerobot_arrow_type(feature):
    """The arrow type of a feature as feature_utils.get_hf_features_from_features makes it:
    shape (1,) -> Value(dtype), (n,) -> Sequence(Value(dtype), length=n) (a fixed-size list)."""
    value = {"float32": pa.float32(), "float64": pa.float64(), "int64": pa.int64()}[
        feature["dtype"]
    ]
    if feature["shape"] == [1]:
        return value
    assert len(feature["shape"]) == 1
    return pa.list_(value, feature["shape"][0])


def check_lerobot_schema(root):
    """The layout of a v3.0 dataset at `root`, as lerobot reads it; returns info.json."""
    info = json.loads((root / "meta/info.json").read_text())
    assert set(info) <= set(LEROBOT_INFO_FIELDS), set(info) - set(LEROBOT_INFO_FIELDS)
    for name in ("codebase_version", "fps", "features"):  # DatasetInfo's required fields
        assert name in info
    for name, kind in LEROBOT_INFO_FIELDS.items():
        assert isinstance(info.get(name), kind) or name not in info, name
    assert info["codebase_version"] == "v3.0"
    assert info["fps"] > 0
    assert info["chunks_size"] > 0
    assert info["data_path"] == LEROBOT_DATA_PATH
    assert info["splits"] == {"train": f"0:{info['total_episodes']}"}
    features = info["features"]
    for name, feature in LEROBOT_DEFAULT_FEATURES.items():
        assert features[name] == feature
    video_keys = [k for k, f in features.items() if f["dtype"] == "video"]
    if video_keys:
        assert info["video_path"] == LEROBOT_VIDEO_PATH
    for key in video_keys:
        assert set(LEROBOT_VIDEO_INFO) <= set(features[key]["info"])
        assert features[key]["info"]["video.fps"] == info["fps"]
        assert features[key]["shape"] == [
            features[key]["info"]["video.height"],
            features[key]["info"]["video.width"],
            3,
        ]
    for feature in features.values():
        assert set(feature) >= {"dtype", "shape", "names"}
        if isinstance(feature["names"], list):
            assert len(feature["names"]) == feature["shape"][-1] or feature["dtype"] == "video"

    data = pq.read_table(sorted((root / "data").glob("*/*.parquet")))
    expected = {k: lerobot_arrow_type(f) for k, f in features.items() if f["dtype"] != "video"}
    assert {f.name: f.type for f in data.schema} == expected
    assert data.num_rows == info["total_frames"]
    np.testing.assert_array_equal(data["index"].to_numpy(), np.arange(info["total_frames"]))

    episodes = pq.read_table(root / LEROBOT_EPISODES_PATH.format(chunk_index=0, file_index=0))
    columns = set(episodes.column_names)
    assert set(LEROBOT_EPISODE_COLUMNS) <= columns
    for key in video_keys:
        assert {f"videos/{key}/{c}" for c in LEROBOT_VIDEO_COLUMNS} <= columns
    for key in features:
        assert {f"stats/{key}/{s}" for s in LEROBOT_STATS} <= columns, key
    assert episodes.num_rows == info["total_episodes"]
    assert episodes["episode_index"].to_pylist() == list(range(info["total_episodes"]))
    lengths = episodes["length"].to_pylist()
    assert sum(lengths) == info["total_frames"]
    assert episodes["dataset_from_index"].to_pylist() == [0, *np.cumsum(lengths)[:-1].tolist()]
    assert episodes["dataset_to_index"].to_pylist() == np.cumsum(lengths).tolist()

    stats = json.loads((root / "meta/stats.json").read_text())
    for key, feature in features.items():
        assert set(LEROBOT_STATS) <= set(stats[key]), key
        shape = [3, 1, 1] if feature["dtype"] == "video" else feature["shape"]
        assert list(np.shape(stats[key]["mean"])) == shape, key
        assert stats[key]["count"] == [info["total_frames"]]

    # io_utils.load_tasks: pd.read_parquet, the task strings as the index, task_index a column.
    tasks = pq.read_table(root / "meta/tasks.parquet")
    assert set(tasks.column_names) == {"task", "task_index"}
    assert json.loads(tasks.schema.metadata[b"pandas"])["index_columns"] == ["task"]
    assert len(tasks) == info["total_tasks"]
    return info


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lerobot")
    episodes = []
    for i, (duration, task) in enumerate(zip(DURATIONS, TASKS, strict=True)):
        demo, camera = write_synthetic_episode(folder, f"take_{i:03d}", duration=duration, seed=i)
        episodes.append(ExportEpisode(i, demo, camera, task, success=i != 1))
    root = export_lerobot(episodes, folder / "dataset", fps=FPS)
    return episodes, root


def test_the_dataset_has_lerobots_v3_layout(exported):
    _, root = exported
    info = check_lerobot_schema(root)
    assert info["total_episodes"] == 3
    assert info["total_tasks"] == 2
    assert info["robot_type"] == "MELFA RV-5AS-D (synthetic)"
    assert info["features"]["observation.state"]["names"][:7] == [
        "x",
        "y",
        "z",
        "qw",
        "qx",
        "qy",
        "qz",
    ]
    assert info["features"]["observation.images.camera"]["info"]["video.codec"] in ("h264", "av1")
    tasks = pq.read_table(root / "meta/tasks.parquet").to_pylist()
    assert {row["task"]: row["task_index"] for row in tasks} == {TASKS[0]: 0, TASKS[2]: 1}


def test_states_and_actions_follow_the_demonstrations(exported):
    episodes, root = exported
    data = pq.read_table(root / "data/chunk-000/file-000.parquet")
    for episode in episodes:
        with h5py.File(episode.demonstration, "r") as f:
            t = f["samples/time"][:]
            p = f["samples/T_base_tool_position"][:]
            q = f["samples/T_base_tool_quaternion"][:]
            joints = f["samples/joint_positions"][:]
            wrench = f["samples/wrench_control"][:]
            p_command = f["samples/T_base_command_position"][:]
        rows = data.filter(pa.compute.equal(data["episode_index"], episode.index))
        m = math.ceil((t[-1] - t[0]) * FPS - 1e-9) + 1
        assert rows.num_rows == m
        state = np.stack(rows["observation.state"].to_numpy(zero_copy_only=False))
        action = np.stack(rows["action"].to_numpy(zero_copy_only=False))
        wrench_out = np.stack(rows["observation.wrench"].to_numpy(zero_copy_only=False))
        timestamps = rows["timestamp"].to_numpy()
        assert_allclose(timestamps, np.arange(m) / FPS, atol=1e-6)  # float32 seconds
        np.testing.assert_array_equal(rows["frame_index"].to_numpy(), np.arange(m))
        first = np.concatenate((p[0], q[0], joints[0]))
        last = np.concatenate((p[-1], q[-1], joints[-1]))
        assert_allclose(state[0], first, atol=1e-6)  # float32 rounding of values < 2
        assert_allclose(state[-1], last, atol=1e-6)
        grid = t[0] + np.arange(m) / FPS
        for k in range(3):  # positions: linear interpolation (np.interp, held past the end)
            assert_allclose(state[:, k], np.interp(grid, t, p[:, k]), atol=1e-6)
            assert_allclose(action[:, k], np.interp(grid, t, p_command[:, k]), atol=1e-6)
        for k in range(6):
            assert_allclose(state[:, 7 + k], np.interp(grid, t, joints[:, k]), atol=1e-6)
            assert_allclose(wrench_out[:, k], np.interp(grid, t, wrench[:, k]), atol=1e-5)
        # quaternions: slerp; between samples 3.5 ms apart it is normalised lerp within 1e-6
        lerp = np.stack([np.interp(grid, t, q[:, k]) for k in range(4)], axis=1)
        lerp /= np.linalg.norm(lerp, axis=1, keepdims=True)
        assert_allclose(state[:, 3:7], lerp, atol=1e-5)
        assert_allclose(np.linalg.norm(state[:, 3:7], axis=1), 1.0, atol=1e-6)


def test_the_video_holds_each_episodes_camera_frames(exported):
    episodes, root = exported
    table = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    key = "videos/observation.images.camera"
    decoded = []
    with av.open(str(root / "videos/observation.images.camera/chunk-000/file-000.mp4")) as video:
        stream = video.streams.video[0]
        for frame in video.decode(stream):
            decoded.append((float(frame.pts * stream.time_base), frame.to_ndarray(format="rgb24")))
    times = np.array([t for t, _ in decoded])
    assert_allclose(np.diff(times), 1 / FPS, atol=1e-6)
    assert sum(row["length"] for row in table) == len(decoded)
    errors = []
    for episode, row in zip(episodes, table, strict=True):
        assert row[f"{key}/chunk_index"] == 0
        assert row[f"{key}/file_index"] == 0
        inside = (times >= row[f"{key}/from_timestamp"] - 1e-6) & (
            times < row[f"{key}/to_timestamp"] - 1e-6
        )
        assert inside.sum() == row["length"]
        with h5py.File(episode.camera, "r") as f:
            frame_times = f["frames/time"][:]
            originals = f["frames/color"][:]
        with h5py.File(episode.demonstration, "r") as f:
            t0 = f["samples/time"][0]
        for k, index in enumerate(np.flatnonzero(inside)):
            at = t0 + k / FPS  # the latest camera frame at or before it (the first before it)
            source = max(np.searchsorted(frame_times, at, side="right") - 1, 0)
            error = np.abs(decoded[index][1].astype(int) - originals[source].astype(int))
            errors.append(error.mean())
            others = [j for j in range(len(originals)) if j != source]
            nearest = min(
                others, key=lambda j: np.abs(decoded[index][1].astype(int) - originals[j]).mean()
            )
            assert error.mean() < np.abs(decoded[index][1].astype(int) - originals[nearest]).mean()
    # Lossy H.264 (crf 23, 4:2:0 chroma) of 64×48 images: a mean error of a few grey levels.
    assert max(errors) < 6.0


def test_stats_describe_the_data(exported):
    _, root = exported
    stats = json.loads((root / "meta/stats.json").read_text())
    data = pq.read_table(root / "data/chunk-000/file-000.parquet")
    state = np.stack(data["observation.state"].to_numpy(zero_copy_only=False)).astype(float)
    assert_allclose(stats["observation.state"]["mean"], state.mean(axis=0), rtol=1e-9, atol=1e-12)
    assert_allclose(stats["observation.state"]["std"], state.std(axis=0), rtol=1e-9, atol=1e-12)
    assert_allclose(stats["observation.state"]["min"], state.min(axis=0))
    image = stats["observation.images.camera"]
    assert 0.0 <= np.min(image["min"]) <= np.max(image["max"]) <= 1.0
    episodes = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert_allclose(
        episodes[0]["stats/observation.state/max"], state[: episodes[0]["length"]].max(axis=0)
    )


def test_without_cameras_there_is_no_video(tmp_path):
    demo, _ = write_synthetic_episode(tmp_path, "take", duration=0.5, camera_rate=None)
    root = export_lerobot([ExportEpisode(0, demo, None, "insert")], tmp_path / "dataset", fps=10)
    info = check_lerobot_schema(root)
    assert info["video_path"] is None
    assert "observation.images.camera" not in info["features"]
    assert info["total_frames"] == 6  # 0.5 s at 10 fps: 0, 0.1, …, 0.5
    assert not (root / "videos").exists()


def test_bad_input_is_refused(tmp_path):
    demo, camera = write_synthetic_episode(tmp_path, "take", duration=0.3)
    partial, _ = write_synthetic_episode(
        tmp_path, "crash", duration=0.3, camera_rate=None, complete=False
    )
    nocam, _ = write_synthetic_episode(tmp_path, "plain", duration=0.3, camera_rate=None)
    out = tmp_path / "dataset"
    good = ExportEpisode(0, demo, camera, "insert")
    with pytest.raises(InvalidInputError, match="no episodes"):
        export_lerobot([], out)
    with pytest.raises(InvalidInputError, match="no demonstration file"):
        export_lerobot([ExportEpisode(0, tmp_path / "none.h5", None, "insert")], out)
    with pytest.raises(InvalidInputError, match="fps"):
        export_lerobot([good], out, fps=0)
    with pytest.raises(InvalidInputError, match="fps"):
        export_lerobot([good], out, fps=-5)
    with pytest.raises(InvalidInputError, match="whole number"):
        export_lerobot([good], out, fps=29.97)
    with pytest.raises(InvalidInputError, match=r"0\.\.1 in order"):
        export_lerobot([good, ExportEpisode(2, demo, camera, "insert")], out)
    with pytest.raises(InvalidInputError, match="camera recording or none"):
        export_lerobot([good, ExportEpisode(1, nocam, None, "insert")], out)
    with pytest.raises(InvalidInputError, match="index must be an integer"):
        ExportEpisode(-1, demo, None, "insert")
    with pytest.raises(InvalidInputError, match="task"):
        ExportEpisode(0, demo, None, " ")
    incomplete = ExportEpisode(0, partial, None, "insert")
    with pytest.raises(InvalidInputError, match=r"incomplete.*allow_incomplete"):
        export_lerobot([incomplete], out)
    assert not out.exists()  # nothing is left of a refused export
    export_lerobot([incomplete], out, allow_incomplete=True, fps=10)
    with pytest.raises(InvalidInputError, match="exists"):
        export_lerobot([incomplete], out, allow_incomplete=True, fps=10)
    export_lerobot([incomplete], out, allow_incomplete=True, fps=20, overwrite=True)
    assert json.loads((out / "meta/info.json").read_text())["fps"] == 20
    assert not list(tmp_path.glob(".dataset.*"))  # no folder left beside it


def test_image_stats_of_many_large_frames_come_from_a_sample_as_lerobots_do():
    from hrca.episodes.lerobot import _image_stats

    rng = np.random.default_rng(5)
    frames = rng.integers(0, 256, (250, 240, 320, 3), dtype=np.uint8)
    frames[..., 0] //= 2  # red in [0, 0.5]
    stats = _image_stats(frames)
    assert stats["count"].tolist() == [250]
    assert stats["mean"].shape == (3, 1, 1)
    full = frames.reshape(-1, 3).mean(axis=0) / 255.0
    np.testing.assert_allclose(stats["mean"].ravel(), full, atol=0.01)  # a sample's mean
    assert stats["max"].ravel()[0] <= 0.5
