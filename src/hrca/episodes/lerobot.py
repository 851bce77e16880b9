"""Export episodes as a LeRobot dataset, format v3.0 (``codebase_version: "v3.0"``), written
directly with pyarrow (the tables) and PyAV (the video), without lerobot itself.

The layout follows lerobot's writer (``src/lerobot/datasets/dataset_writer.py``,
``dataset_metadata.py``, ``utils.py``, ``compute_stats.py``, ``video_utils.py``)::

    meta/info.json                           schema, fps, path templates, totals
    meta/stats.json                          per feature: min, max, mean, std, count, q01..q99
    meta/tasks.parquet                       task_index, with the task as the (pandas) index
    meta/episodes/chunk-000/file-000.parquet one row per episode: lengths, offsets, stats
    data/chunk-CCC/file-FFF.parquet          one row per frame, many episodes a file
    videos/observation.images.camera/chunk-CCC/file-FFF.mp4   the frames, episodes one after
                                             another (frame k of the file at k / fps)

Features, at `fps` frames per second (each episode resampled, `export_episode.resample`):

- ``observation.state`` float32 (13,): the measured tool pose T_base_tool, position [m] and
  quaternion (w, x, y, z; hrca's order, kept), then the joints q1..q6 [rad];
- ``observation.wrench`` float32 (6,): the compensated wrench [N, N·m] in the demonstration's
  control frame (``control_frame``, the tool frame by default);
- ``action`` float32 (7,): the commanded tool pose, position [m] + quaternion (w, x, y, z);
- ``observation.images.camera`` (video, where the episodes have camera recordings): the
  latest camera frame at or before each frame's time;
- ``timestamp`` float32 [s] from the episode's start, ``frame_index``, ``episode_index``,
  ``index`` (over the dataset), ``task_index`` int64.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from fractions import Fraction
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from hrca.episodes.export_episode import (
    POSE_NAMES,
    STATE_NAMES,
    WRENCH_NAMES,
    ExportEpisode,
    ResampledEpisode,
    check_fps,
    load_episodes,
    require,
    resample,
)
from hrca.episodes.output_folder import atomic_folder
from hrca.errors import InvalidInputError

CODEBASE_VERSION: Final = "v3.0"
VIDEO_KEY: Final = "observation.images.camera"
#: lerobot's defaults (``utils.py``): files per chunk folder, file sizes that start a new file.
CHUNKS_SIZE: Final = 1000
DATA_FILES_SIZE_IN_MB: Final = 100
VIDEO_FILES_SIZE_IN_MB: Final = 200
DATA_PATH: Final = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH: Final = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH: Final = "meta/episodes/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
#: The quantiles of lerobot's stats (``compute_stats.py``'s DEFAULT_QUANTILES).
QUANTILES: Final = (0.01, 0.10, 0.50, 0.90, 0.99)
#: Video codecs tried in turn (lerobot decodes each): H.264, then SVT-AV1 (lerobot's default).
CODECS: Final = ("libx264", "libsvtav1")
#: Keyframe interval [frames]: lerobot encodes with g = 2 so that a random frame decodes fast.
GOP_SIZE: Final = 2
PIX_FMT: Final = "yuv420p"

_DEFAULT_FEATURES: Final = {
    "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    "frame_index": {"dtype": "int64", "shape": [1], "names": None},
    "episode_index": {"dtype": "int64", "shape": [1], "names": None},
    "index": {"dtype": "int64", "shape": [1], "names": None},
    "task_index": {"dtype": "int64", "shape": [1], "names": None},
}


def _chunk_file(number: int) -> tuple[int, int]:
    """(chunk_index, file_index) of the `number`-th file (lerobot's update_chunk_file_indices)."""
    return number // CHUNKS_SIZE, number % CHUNKS_SIZE


def _feature_stats(values: NDArray) -> dict[str, NDArray]:
    """lerobot's stats of (n, d) values over axis 0: min, max, mean, std, count, q01..q99."""
    values = np.asarray(values, dtype=np.float64)
    stats = {
        "min": values.min(axis=0),
        "max": values.max(axis=0),
        "mean": values.mean(axis=0),
        "std": values.std(axis=0),
        "count": np.array([values.shape[0]]),
    }
    for q in QUANTILES:
        stats[f"q{round(q * 100):02d}"] = np.quantile(values, q, axis=0)
    return stats


def _image_stats(frames: NDArray) -> dict[str, NDArray]:
    """Per-channel stats of (n, H, W, 3) uint8 frames, in [0, 1], shape (3, 1, 1) (lerobot's
    image stats: reduced over frames, height and width, divided by 255); count: frames.

    As lerobot's `compute_episode_stats`, from a sample of the frames (evenly spaced: all of
    up to 100, then n^0.75, at most 10 000) at a stride that brings images of 300 px or more
    down to about 150 px."""
    n, height, width = frames.shape[:3]
    samples = n if n < 100 else max(100, min(int(n**0.75), 10_000))
    chosen = frames[np.round(np.linspace(0, n - 1, samples)).astype(int)]
    if max(height, width) >= 300:
        stride = int(max(height, width) / 150)
        chosen = chosen[:, ::stride, ::stride]
    stats = _feature_stats(chosen.reshape(-1, 3).astype(np.float64) / 255.0)
    shaped = {name: value.reshape(3, 1, 1) for name, value in stats.items() if name != "count"}
    return shaped | {"count": np.array([n])}


def _tolist(stats: dict[str, NDArray]) -> dict[str, Any]:
    return {name: np.asarray(value).tolist() for name, value in stats.items()}


class _VideoFiles:
    """The mp4 files of one video key: episodes appended, a new file once one passes the size."""

    def __init__(self, root: Path, fps: int, height: int, width: int, codec: str, crf: int):
        self.root, self.fps, self.height, self.width = root, fps, height, width
        self.codec, self.crf = codec, crf
        self.number = -1  # files started
        self.container: Any = None
        self.stream: Any = None
        self.frames_in_file = 0

    def path(self, number: int) -> Path:
        chunk, file = _chunk_file(number)
        return self.root / VIDEO_PATH.format(
            video_key=VIDEO_KEY, chunk_index=chunk, file_index=file
        )

    def _start(self) -> None:
        import av

        self.close()
        self.number += 1
        path = self.path(self.number)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.container = av.open(str(path), "w")
        self.stream = self.container.add_stream(self.codec, rate=self.fps)
        self.stream.width, self.stream.height = self.width, self.height
        self.stream.pix_fmt = PIX_FMT
        self.stream.codec_context.gop_size = GOP_SIZE
        self.stream.options = {"crf": str(self.crf)}
        self.frames_in_file = 0

    def add_episode(self, frames: NDArray) -> dict[str, Any]:
        """Append `frames` (M, H, W, 3) uint8: the episode's video columns."""
        import av

        if self.container is None or (
            self.path(self.number).stat().st_size >= VIDEO_FILES_SIZE_IN_MB * 1024 * 1024
        ):
            self._start()
        start = self.frames_in_file
        time_base = Fraction(1, self.fps)
        for image in frames:
            frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(image), format="rgb24")
            frame.pts = self.frames_in_file
            frame.time_base = time_base
            for packet in self.stream.encode(frame):
                self.container.mux(packet)
            self.frames_in_file += 1
        chunk, file = _chunk_file(self.number)
        return {
            f"videos/{VIDEO_KEY}/chunk_index": chunk,
            f"videos/{VIDEO_KEY}/file_index": file,
            f"videos/{VIDEO_KEY}/from_timestamp": start / self.fps,
            f"videos/{VIDEO_KEY}/to_timestamp": self.frames_in_file / self.fps,
        }

    def close(self) -> None:
        if self.container is not None:
            for packet in self.stream.encode(None):
                self.container.mux(packet)
            self.container.close()
            self.container = None

    def info(self) -> dict[str, Any]:
        """The feature's ``info`` block, probed from the first file as lerobot's get_video_info."""
        import av

        with av.open(str(self.path(0))) as container:
            stream = container.streams.video[0]
            return {
                "video.height": stream.height,
                "video.width": stream.width,
                "video.codec": stream.codec.canonical_name,
                "video.pix_fmt": stream.pix_fmt,
                "video.fps": int(stream.base_rate),
                "video.channels": 3,
                "video.g": GOP_SIZE,
                "video.crf": self.crf,
                "is_depth_map": False,
                "has_audio": False,
            }


def pick_codec() -> str:
    """The first of `CODECS` that this PyAV can encode, or InvalidInputError."""
    import av

    for codec in CODECS:
        if codec in av.codecs_available:
            return codec
    raise InvalidInputError(f"PyAV has none of the video encoders {list(CODECS)}")


def export_lerobot(
    episodes: Sequence[ExportEpisode],
    out_dir: str | os.PathLike,
    fps: float = 30.0,
    robot_type: str | None = None,
    *,
    crf: int = 23,
    allow_incomplete: bool = False,
    overwrite: bool = False,
) -> Path:
    """Write `episodes` as a LeRobot v3.0 dataset in the folder `out_dir`; returns it.

    Parameters
    ----------
    episodes : sequence of ExportEpisode
        Indices 0..N−1 in order (lerobot finds episode i in row i of its episode table).
        Every episode has a camera recording (of one image size, even width and height for
        the yuv420p video), or none has (the dataset then has no video feature).
    out_dir : str or os.PathLike
        The dataset's root folder; built beside it and renamed into place when complete.
    fps : float
        Frames per second, a whole number (lerobot stores it as an integer).
    robot_type : str, optional
        ``info.json``'s robot_type; by default the first demonstration's ``robot``.
    crf : int
        The video's constant rate factor (0–51: lower is better quality, bigger files).
    allow_incomplete : bool
        Export demonstrations whose writer never closed them (a crash); refused by default.
    overwrite : bool
        Replace an existing `out_dir`.

    Raises
    ------
    InvalidInputError
        Bad arguments or episodes (see `export_episode.load_episodes`), an fps that is not
        a whole number > 0, indices that are not 0..N−1, odd image sizes, an existing
        `out_dir` without `overwrite`.
    FileFormatError
        A demonstration or camera file that is not one.
    FileWriteError
        The folder cannot be written.
    """
    require("pyarrow", "av")
    fps = check_fps(fps)
    if fps != round(fps):
        raise InvalidInputError(f"fps must be a whole number for LeRobot (an integer), got {fps}")
    fps_int = round(fps)
    if isinstance(crf, bool) or not isinstance(crf, int) or not 0 <= crf <= 51:
        raise InvalidInputError(f"crf must be an integer in 0..51, got {crf!r}")
    if Path(out_dir).exists() and not overwrite:  # (before reading every episode)
        raise InvalidInputError(f"{out_dir} exists; pass overwrite=True to replace it")
    loaded = load_episodes(episodes, allow_incomplete=allow_incomplete, camera="all-or-none")
    indices = [item.episode.index for item in loaded]
    if indices != list(range(len(loaded))):
        raise InvalidInputError(
            f"LeRobot episode indices must be 0..{len(loaded) - 1} in order, got {indices}"
        )
    if robot_type is None:
        robot_type = str(loaded[0].demonstration.metadata.get("robot", "")) or None
    elif not isinstance(robot_type, str):
        raise InvalidInputError(f"robot_type must be a string or None, got {robot_type!r}")
    resampled = [resample(item, fps) for item in loaded]
    has_video = loaded[0].camera is not None
    height = width = 0
    if has_video:
        height, width = loaded[0].camera.color.shape[1:3]  # type: ignore[union-attr]
        if height % 2 or width % 2:
            raise InvalidInputError(
                f"the camera images are {width}×{height}: {PIX_FMT} video needs an even width "
                "and height"
            )
    codec = pick_codec() if has_video else ""

    tasks: dict[str, int] = {}
    for item in resampled:
        tasks.setdefault(item.episode.task, len(tasks))

    features = _features(height, width, has_video)
    with atomic_folder(out_dir, overwrite=overwrite) as root:
        episode_rows, all_stats, video_info = _write_data_and_videos(
            root, resampled, tasks, fps_int, height, width, codec, crf, has_video
        )
        if video_info is not None:
            features[VIDEO_KEY]["info"] = video_info
        total_frames = sum(len(item) for item in resampled)
        info = {
            "codebase_version": CODEBASE_VERSION,
            "robot_type": robot_type,
            "total_episodes": len(resampled),
            "total_frames": total_frames,
            "total_tasks": len(tasks),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": DATA_FILES_SIZE_IN_MB,
            "video_files_size_in_mb": VIDEO_FILES_SIZE_IN_MB,
            "fps": fps_int,
            "splits": {"train": f"0:{len(resampled)}"},
            "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if has_video else None,
            "features": features,
        }
        (root / "meta").mkdir(exist_ok=True)
        (root / "meta" / "info.json").write_text(json.dumps(info, indent=4) + "\n")
        (root / "meta" / "stats.json").write_text(json.dumps(all_stats, indent=4) + "\n")
        _write_tasks(root / "meta" / "tasks.parquet", tasks)
        _write_episodes(root, episode_rows)
    return Path(out_dir)


def _features(height: int, width: int, has_video: bool) -> dict[str, dict[str, Any]]:
    features: dict[str, dict[str, Any]] = {
        "observation.state": {"dtype": "float32", "shape": [13], "names": list(STATE_NAMES)},
        "observation.wrench": {"dtype": "float32", "shape": [6], "names": list(WRENCH_NAMES)},
        "action": {"dtype": "float32", "shape": [7], "names": list(POSE_NAMES)},
    }
    if has_video:
        features[VIDEO_KEY] = {
            "dtype": "video",
            "shape": [height, width, 3],
            "names": ["height", "width", "channels"],
        }
    features.update({name: dict(value) for name, value in _DEFAULT_FEATURES.items()})
    return features


def _frame_table(item: ResampledEpisode, start: int, task_index: int) -> Any:
    import pyarrow as pa

    m = len(item)

    def vectors(values: NDArray) -> Any:
        values = np.ascontiguousarray(values, dtype=np.float32)
        return pa.FixedSizeListArray.from_arrays(pa.array(values.ravel()), values.shape[1])

    return pa.table(
        {
            "observation.state": vectors(item.state()),
            "observation.wrench": vectors(item.wrench_control),
            "action": vectors(item.action()),
            "timestamp": pa.array(item.timestamps.astype(np.float32)),
            "frame_index": pa.array(np.arange(m, dtype=np.int64)),
            "episode_index": pa.array(np.full(m, item.episode.index, dtype=np.int64)),
            "index": pa.array(np.arange(start, start + m, dtype=np.int64)),
            "task_index": pa.array(np.full(m, task_index, dtype=np.int64)),
        }
    )


def _table_stats(table: Any, frames: NDArray | None) -> dict[str, dict[str, NDArray]]:
    """The stats of each feature of a frame table (and of its video frames)."""
    import pyarrow as pa

    stats = {}
    for name in table.column_names:
        column = table.column(name).combine_chunks()
        if pa.types.is_fixed_size_list(column.type):
            values = np.asarray(column.flatten()).reshape(-1, column.type.list_size)
        else:
            values = np.asarray(column).reshape(-1, 1)
        stats[name] = _feature_stats(values)
    if frames is not None:
        stats[VIDEO_KEY] = _image_stats(frames)
    return stats


def _write_data_and_videos(
    root: Path,
    resampled: list[ResampledEpisode],
    tasks: dict[str, int],
    fps: int,
    height: int,
    width: int,
    codec: str,
    crf: int,
    has_video: bool,
) -> tuple[list[dict[str, Any]], dict[str, Any], dict[str, Any] | None]:
    """Write the frame tables and videos; the episode rows, the dataset's stats and the video
    feature's info block (None without video)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    videos = _VideoFiles(root, fps, height, width, codec, crf) if has_video else None
    writer: Any = None
    data_number = -1
    data_path = root
    rows: list[dict[str, Any]] = []
    tables = []
    all_frames = []
    start = 0
    try:
        for item in resampled:
            if writer is None or data_path.stat().st_size >= DATA_FILES_SIZE_IN_MB * 1024 * 1024:
                if writer is not None:
                    writer.close()
                data_number += 1
                chunk, file = _chunk_file(data_number)
                data_path = root / DATA_PATH.format(chunk_index=chunk, file_index=file)
                data_path.parent.mkdir(parents=True, exist_ok=True)
                writer = None
            table = _frame_table(item, start, tasks[item.episode.task])
            if writer is None:
                writer = pq.ParquetWriter(data_path, table.schema, compression="snappy")
            writer.write_table(table)
            tables.append(table)
            frames = item.color()
            chunk, file = _chunk_file(data_number)
            row: dict[str, Any] = {
                "episode_index": item.episode.index,
                "tasks": [item.episode.task],
                "length": len(item),
                "data/chunk_index": chunk,
                "data/file_index": file,
                "dataset_from_index": start,
                "dataset_to_index": start + len(item),
            }
            if videos is not None and frames is not None:
                row.update(videos.add_episode(frames))
                all_frames.append(frames)
            row["meta/episodes/chunk_index"] = 0
            row["meta/episodes/file_index"] = 0
            for feature, stats in _table_stats(table, frames).items():
                for stat, value in stats.items():
                    row[f"stats/{feature}/{stat}"] = np.asarray(value).tolist()
            rows.append(row)
            start += len(item)
    finally:
        if writer is not None:
            writer.close()
        if videos is not None:
            videos.close()
    everything = pa.concat_tables(tables)
    dataset_stats = _table_stats(everything, np.concatenate(all_frames) if all_frames else None)
    stats_lists = {name: _tolist(stats) for name, stats in dataset_stats.items()}
    return rows, stats_lists, None if videos is None else videos.info()


def _write_tasks(path: Path, tasks: dict[str, int]) -> None:
    """meta/tasks.parquet as pandas writes lerobot's DataFrame: the column task_index, the
    task strings as its index (``io_utils.write_tasks``/``load_tasks``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(
        {
            "task_index": pa.array(list(tasks.values()), pa.int64()),
            "task": pa.array(list(tasks), pa.string()),
        }
    )
    pandas_metadata = {
        "index_columns": ["task"],
        "column_indexes": [
            {
                "name": None,
                "field_name": None,
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": {"encoding": "UTF-8"},
            }
        ],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": None,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": None,
            },
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.3",
    }
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_metadata).encode()})
    pq.write_table(table, path)


def _write_episodes(root: Path, rows: list[dict[str, Any]]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = root / EPISODES_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = {name: [row[name] for row in rows] for name in rows[0]}
    pq.write_table(pa.table(columns), path)


__all__ = [
    "CODEBASE_VERSION",
    "CODECS",
    "VIDEO_KEY",
    "export_lerobot",
    "pick_codec",
]
