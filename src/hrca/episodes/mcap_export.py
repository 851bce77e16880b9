"""Export episodes as one MCAP file for Foxglove (written with ``foxglove-sdk``).

All episodes go into one file, one after another on one timeline: episode k starts
`GAP_S` after episode k − 1 ended, the first at its demonstration's ``created`` time (UTC),
so one file holds a dataset and Foxglove's timeline scrubs through it; an MCAP metadata
record ``episode`` per episode gives its index, task, success, source file and start/end
log times [ns]. Messages come at the recorded rate (no resampling); log time = publish
time = the message's ``timestamp``.

Topics:

- ``/tf`` (foxglove.FrameTransform): ``base`` → ``tool`` every sample (the measured
  T_base_tool), ``tool`` → the sensor frame and ``base`` → ``camera`` once per episode;
  quaternions converted to Foxglove's (x, y, z, w) from hrca's (w, x, y, z);
- ``/command`` (foxglove.PoseInFrame, frame ``base``): the commanded tool pose every sample;
- ``/joints`` (JSON schema ``hrca.JointPositions``): {timestamp, names q1..q6, positions
  [rad]} every sample;
- ``/wrench`` (JSON schema ``hrca.Wrench``): the raw wrench in the sensor frame and the
  compensated one in the control frame, each {frame_id, force {x, y, z} [N], torque
  {x, y, z} [N·m]};
- ``/camera/color`` (foxglove.RawImage ``rgb8``), ``/camera/depth`` (RawImage ``32FC1``,
  metres), ``/camera/calibration`` (foxglove.CameraCalibration, K from the intrinsics,
  ``plumb_bob`` distortion), frame ``camera``, at each camera frame;
- ``/events`` (foxglove.Log): the demonstration's events (pedal presses, steps, stops), and
  an info line at each episode's start.
"""

from __future__ import annotations

import datetime
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

import numpy as np

from hrca.episodes.export_episode import ExportEpisode, LoadedEpisode, load_episodes, require
from hrca.errors import InvalidInputError
from hrca.files import atomic_write, writable_target
from hrca.geometry import Pose

#: The pause on the timeline between one episode's end and the next one's start [s].
GAP_S: Final = 1.0
BASE_FRAME: Final = "base"
TOOL_FRAME: Final = "tool"
CAMERA_FRAME: Final = "camera"

WRENCH_SCHEMA: Final = {
    "title": "hrca.Wrench",
    "description": "The F/T sensor's wrench: raw (sensor frame) and compensated (control frame)",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        **{
            name: {
                "type": "object",
                "description": meaning,
                "properties": {
                    "frame_id": {"type": "string"},
                    "force": {
                        "type": "object",
                        "description": "[N]",
                        "properties": {a: {"type": "number"} for a in "xyz"},
                    },
                    "torque": {
                        "type": "object",
                        "description": "[N·m]",
                        "properties": {a: {"type": "number"} for a in "xyz"},
                    },
                },
            }
            for name, meaning in (
                ("raw", "as measured, in the sensor frame"),
                ("compensated", "tared, gravity-compensated, filtered, in the control frame"),
            )
        },
    },
}
JOINTS_SCHEMA: Final = {
    "title": "hrca.JointPositions",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}},
        },
        "names": {"type": "array", "items": {"type": "string"}},
        "positions": {"type": "array", "items": {"type": "number"}, "description": "[rad]"},
    },
}


def _created_ns(loaded: LoadedEpisode) -> int:
    """The demonstration's ``created`` time [ns since the Unix epoch], or 0 if unreadable."""
    created = str(loaded.demonstration.metadata.get("created", ""))
    try:
        moment = datetime.datetime.fromisoformat(created)
    except ValueError:
        return 0
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=datetime.UTC)
    since_epoch = moment - datetime.datetime(1970, 1, 1, tzinfo=datetime.UTC)
    return since_epoch // datetime.timedelta(microseconds=1) * 1000


def episode_starts(loaded: Sequence[LoadedEpisode]) -> list[int]:
    """The log time [ns] of each episode's first sample (see the module's notes)."""
    starts = []
    start = _created_ns(loaded[0])
    for item in loaded:
        starts.append(start)
        times = item.demonstration.times
        start += round((times[-1] - times[0] + GAP_S) * 1e9)
    return starts


def export_mcap(
    episodes: Sequence[ExportEpisode],
    out_file: str | os.PathLike,
    *,
    allow_incomplete: bool = False,
    overwrite: bool = False,
) -> Path:
    """Write `episodes` into one MCAP file at `out_file` (atomically); returns its path.

    Raises
    ------
    InvalidInputError
        Bad episodes (see `export_episode.load_episodes`), an existing file without
        `overwrite`.
    FileFormatError, FileWriteError
        A file that is not what it should be; the output cannot be written.
    """
    require("foxglove")
    target = writable_target(out_file)
    if target.exists() and not overwrite:
        raise InvalidInputError(f"{out_file} exists; pass overwrite=True to replace it")
    loaded = load_episodes(episodes, allow_incomplete=allow_incomplete)
    starts = episode_starts(loaded)
    with atomic_write(out_file) as temporary:
        _write(temporary, loaded, starts)
    return Path(out_file)


def _write(path: Path, loaded: list[LoadedEpisode], starts: list[int]) -> None:
    import foxglove
    from foxglove import channels, messages

    context = foxglove.Context()
    writer = foxglove.open_mcap(path, allow_overwrite=True, context=context)
    try:
        tf = channels.FrameTransformChannel("/tf", context=context)
        command = channels.PoseInFrameChannel("/command", context=context)
        events = channels.LogChannel("/events", context=context)
        wrench = foxglove.Channel("/wrench", schema=WRENCH_SCHEMA, context=context)
        joints = foxglove.Channel("/joints", schema=JOINTS_SCHEMA, context=context)
        color = channels.RawImageChannel("/camera/color", context=context)
        depth = channels.RawImageChannel("/camera/depth", context=context)
        calibration = channels.CameraCalibrationChannel("/camera/calibration", context=context)

        def stamp(ns: int) -> Any:
            return messages.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)

        def transform(ns: int, parent: str, child: str, pose: Pose) -> Any:
            return messages.FrameTransform(
                timestamp=stamp(ns),
                parent_frame_id=parent,
                child_frame_id=child,
                translation=messages.Vector3(
                    x=pose.position[0], y=pose.position[1], z=pose.position[2]
                ),
                rotation=_quaternion(messages, pose.quaternion),
            )

        for item, start in zip(loaded, starts, strict=True):
            demo = item.demonstration
            t0 = float(demo.times[0])
            log_times = start + np.rint((demo.times - t0) * 1e9).astype(np.int64)
            sensor_frame = str(demo.metadata.get("sensor_frame", "sensor"))
            control_frame = (
                TOOL_FRAME if demo.metadata.get("control_frame") == "tool" else BASE_FRAME
            )
            episode = item.episode
            end = int(log_times[-1])
            writer.write_metadata(
                "episode",
                {
                    "index": str(episode.index),
                    "task": episode.task,
                    "success": "unknown"
                    if episode.success is None
                    else str(episode.success).lower(),
                    "demonstration": str(episode.demonstration),
                    "camera": "" if episode.camera is None else str(episode.camera),
                    "start_ns": str(start),
                    "end_ns": str(end),
                    "complete": str(demo.complete).lower(),
                },
            )
            events.log(
                messages.Log(
                    timestamp=stamp(start),
                    level=messages.LogLevel.Info,
                    message=f"episode {episode.index}: {episode.task}",
                    name="hrca.episodes",
                ),
                log_time=start,
            )
            tf.log(transform(start, TOOL_FRAME, sensor_frame, demo.T_tool_sensor), log_time=start)
            if item.camera is not None:
                tf.log(
                    transform(start, BASE_FRAME, CAMERA_FRAME, item.camera.T_base_camera),
                    log_time=start,
                )
            for i in range(len(demo)):
                ns = int(log_times[i])
                tf.log(transform(ns, BASE_FRAME, TOOL_FRAME, demo.tool_pose(i)), log_time=ns)
                commanded = Pose(demo.commanded_positions[i], demo.commanded_quaternions[i])
                command.log(
                    messages.PoseInFrame(
                        timestamp=stamp(ns),
                        frame_id=BASE_FRAME,
                        pose=messages.Pose(
                            position=messages.Vector3(
                                x=commanded.position[0],
                                y=commanded.position[1],
                                z=commanded.position[2],
                            ),
                            orientation=_quaternion(messages, commanded.quaternion),
                        ),
                    ),
                    log_time=ns,
                )
                wrench.log(
                    {
                        "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
                        "raw": _wrench(sensor_frame, demo.wrench_raw[i]),
                        "compensated": _wrench(control_frame, demo.wrench_control[i]),
                    },
                    log_time=ns,
                )
                joints.log(
                    {
                        "timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
                        "names": [f"q{k}" for k in range(1, 7)],
                        "positions": [float(q) for q in demo.joints[i]],
                    },
                    log_time=ns,
                )
            for time_s, name in demo.events:
                ns = start + round((time_s - t0) * 1e9)
                level = (
                    messages.LogLevel.Warning if name.startswith("stop") else messages.LogLevel.Info
                )
                events.log(
                    messages.Log(
                        timestamp=stamp(ns), level=level, message=name, name="demonstration"
                    ),
                    log_time=ns,
                )
            if item.camera is not None:
                _write_camera(item, start, t0, stamp, messages, color, depth, calibration)
    finally:
        writer.close()


def _quaternion(messages: Any, q_wxyz: np.ndarray) -> Any:
    """A foxglove Quaternion from hrca's (w, x, y, z): Foxglove's fields are x, y, z, w."""
    w, x, y, z = (float(v) for v in q_wxyz)
    return messages.Quaternion(x=x, y=y, z=z, w=w)


def _wrench(frame_id: str, values: np.ndarray) -> dict[str, Any]:
    fx, fy, fz, tx, ty, tz = (float(v) for v in values)
    return {
        "frame_id": frame_id,
        "force": {"x": fx, "y": fy, "z": fz},
        "torque": {"x": tx, "y": ty, "z": tz},
    }


def _write_camera(
    item: LoadedEpisode,
    start: int,
    t0: float,
    stamp: Any,
    messages: Any,
    color: Any,
    depth: Any,
    calibration: Any,
) -> None:
    camera = item.camera
    assert camera is not None
    intrinsics = camera.intrinsics
    K = intrinsics.matrix()
    P = np.zeros((3, 4))
    P[:, :3] = K
    for k in range(len(camera)):
        ns = start + round((float(camera.times[k]) - t0) * 1e9)
        if ns < start:
            ns = start  # a frame before the demonstration's first sample: at the episode's start
        image = np.ascontiguousarray(camera.color[k])
        color.log(
            messages.RawImage(
                timestamp=stamp(ns),
                frame_id=CAMERA_FRAME,
                width=intrinsics.width,
                height=intrinsics.height,
                encoding="rgb8",
                step=intrinsics.width * 3,
                data=image.tobytes(),
            ),
            log_time=ns,
        )
        if camera.depth is not None:
            metres = np.ascontiguousarray(camera.depth[k], dtype="<f4")
            depth.log(
                messages.RawImage(
                    timestamp=stamp(ns),
                    frame_id=CAMERA_FRAME,
                    width=intrinsics.width,
                    height=intrinsics.height,
                    encoding="32FC1",
                    step=intrinsics.width * 4,
                    data=metres.tobytes(),
                ),
                log_time=ns,
            )
        calibration.log(
            messages.CameraCalibration(
                timestamp=stamp(ns),
                frame_id=CAMERA_FRAME,
                width=intrinsics.width,
                height=intrinsics.height,
                distortion_model="plumb_bob",
                D=[float(d) for d in intrinsics.distortion],
                K=[float(v) for v in K.ravel()],
                R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                P=[float(v) for v in P.ravel()],
            ),
            log_time=ns,
        )


__all__ = ["GAP_S", "JOINTS_SCHEMA", "WRENCH_SCHEMA", "episode_starts", "export_mcap"]
