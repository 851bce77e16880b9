"""The MCAP export, read back with the mcap reader and its protobuf decoder only."""

import json
from collections import defaultdict
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from numpy.testing import assert_allclose

from hrca.episodes.camera_recording import CameraRecordingWriter
from hrca.episodes.export_episode import ExportEpisode
from hrca.episodes.mcap_export import GAP_S, export_mcap
from hrca.episodes.synthetic import (
    INTRINSICS,
    T_BASE_CAMERA,
    synthetic_image,
    write_synthetic_episode,
)
from hrca.errors import InvalidInputError


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("mcap")
    episodes = []
    for i, duration in enumerate((0.6, 0.4)):
        demo, camera = write_synthetic_episode(
            folder, f"take_{i:03d}", duration=duration, seed=i, depth=i == 0
        )
        episodes.append(ExportEpisode(i, demo, camera, "insert the bolt", success=True))
    path = export_mcap(episodes, folder / "episodes.mcap")
    messages = defaultdict(list)
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        metadata = [record.metadata for record in reader.iter_metadata()]
        for schema, channel, message in reader.iter_messages():
            decoded = json.loads(message.data) if channel.message_encoding == "json" else None
            messages[channel.topic].append((message.log_time, schema.name, decoded, message))
        f.seek(0)
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = defaultdict(list)
        protobuf = [c.topic for c in summary.channels.values() if c.message_encoding == "protobuf"]
        for _, channel, message, proto in reader.iter_decoded_messages(topics=protobuf):
            decoded[channel.topic].append((message.log_time, proto))
    demos = []
    for episode in episodes:
        with h5py.File(episode.demonstration, "r") as f:
            demos.append({name: f[f"samples/{name}"][:] for name in f["samples"]})
            demos[-1]["events"] = list(
                zip(f["events/time"][:], f["events/name"].asstr()[:], strict=True)
            )
    return SimpleNamespace(
        episodes=episodes,
        summary=summary,
        metadata=metadata,
        messages=messages,
        decoded=decoded,
        demos=demos,
    )


def test_every_sample_is_on_the_timeline(exported):
    x = exported
    topics = {channel.topic for channel in x.summary.channels.values()}
    assert {"/tf", "/wrench", "/camera/color", "/camera/calibration", "/events"} <= topics
    assert [m["index"] for m in x.metadata] == ["0", "1"]
    starts = [int(m["start_ns"]) for m in x.metadata]
    # one after another: the second starts GAP_S after the first ended
    duration_0 = x.demos[0]["time"][-1] - x.demos[0]["time"][0]
    assert starts[1] - starts[0] == pytest.approx((duration_0 + GAP_S) * 1e9, abs=2)
    tool = [(t, m) for t, m in x.decoded["/tf"] if m.child_frame_id == "tool"]
    assert len(tool) == sum(len(d["time"]) for d in x.demos)
    times = np.array([t for t, _ in tool])
    assert (np.diff(times) > 0).all()
    n0 = len(x.demos[0]["time"])
    for k, (start, demo) in enumerate(zip(starts, x.demos, strict=True)):
        part = tool[:n0] if k == 0 else tool[n0:]
        offsets = np.rint((demo["time"] - demo["time"][0]) * 1e9).astype(np.int64)
        np.testing.assert_array_equal([t - start for t, _ in part], offsets)
        i = len(part) // 2
        message = part[i][1]
        assert message.parent_frame_id == "base"
        assert message.timestamp.seconds * 10**9 + message.timestamp.nanos == part[i][0]
        p = demo["T_base_tool_position"][i]
        q = demo["T_base_tool_quaternion"][i]  # (w, x, y, z)
        assert_allclose(
            [message.translation.x, message.translation.y, message.translation.z], p, atol=1e-12
        )
        rotation = message.rotation
        assert_allclose(
            [rotation.x, rotation.y, rotation.z, rotation.w], [q[1], q[2], q[3], q[0]], atol=1e-12
        )


def test_the_wrench_carries_both_frames(exported):
    x = exported
    wrench = x.messages["/wrench"]
    assert len(wrench) == sum(len(d["time"]) for d in x.demos)
    _, schema_name, message, _ = wrench[10]
    assert schema_name == "hrca.Wrench"
    assert message["raw"]["frame_id"] == "ft_sensor"
    assert message["compensated"]["frame_id"] == "tool"
    raw = x.demos[0]["wrench_sensor"][10]
    control = x.demos[0]["wrench_control"][10]
    got_raw = [message["raw"]["force"][a] for a in "xyz"] + [
        message["raw"]["torque"][a] for a in "xyz"
    ]
    got_control = [message["compensated"]["force"][a] for a in "xyz"] + [
        message["compensated"]["torque"][a] for a in "xyz"
    ]
    assert_allclose(got_raw, raw, atol=1e-12)
    assert_allclose(got_control, control, atol=1e-12)


def test_the_camera_images_and_calibration(exported):
    x = exported
    with h5py.File(x.episodes[0].camera, "r") as f:
        originals = f["frames/color"][:]
        depth = f["frames/depth"][:]
        fx = f["intrinsics"].attrs["fx"]
        cx = f["intrinsics"].attrs["cx"]
    with h5py.File(x.episodes[1].camera, "r") as f:
        n_second = f["frames/color"].shape[0]
    images = x.decoded["/camera/color"]
    assert len(images) == len(originals) + n_second
    first = images[0][1]
    assert (first.width, first.height, first.encoding, first.frame_id) == (64, 48, "rgb8", "camera")
    np.testing.assert_array_equal(
        np.frombuffer(first.data, dtype=np.uint8).reshape(48, 64, 3), originals[0]
    )
    depths = x.decoded["/camera/depth"]
    assert len(depths) == len(depth)  # the second episode has no depth
    assert depths[0][1].encoding == "32FC1"
    np.testing.assert_array_equal(
        np.frombuffer(depths[0][1].data, dtype="<f4").reshape(48, 64), depth[0]
    )
    calibration = x.decoded["/camera/calibration"][0][1]
    K = np.array(calibration.K).reshape(3, 3)
    assert_allclose(K, [[fx, 0, cx], [0, fx, 23.5], [0, 0, 1]])
    assert calibration.distortion_model == "plumb_bob"


def test_the_events_are_logged(exported):
    x = exported
    logged = [m.message for _, m in x.decoded["/events"]]
    names = [name for demo in x.demos for _, name in demo["events"]]
    assert [m for m in logged if not m.startswith("episode")] == names
    assert logged[0] == "episode 0: insert the bolt"
    assert "stop:pedal" in logged


def test_bad_input_is_refused(tmp_path):
    demo, _ = write_synthetic_episode(tmp_path, "take", duration=0.2, camera_rate=None)
    partial, _ = write_synthetic_episode(
        tmp_path, "crash", duration=0.2, camera_rate=None, complete=False
    )
    out = tmp_path / "x.mcap"
    with pytest.raises(InvalidInputError, match="no episodes"):
        export_mcap([], out)
    with pytest.raises(InvalidInputError, match="no camera file"):
        export_mcap([ExportEpisode(0, demo, tmp_path / "none.camera.h5", "insert")], out)
    with pytest.raises(InvalidInputError, match="incomplete"):
        export_mcap([ExportEpisode(0, partial, None, "insert")], out)
    assert not out.exists()
    export_mcap([ExportEpisode(0, partial, None, "insert")], out, allow_incomplete=True)
    with pytest.raises(InvalidInputError, match="exists"):
        export_mcap([ExportEpisode(0, demo, None, "insert")], out)
    camera = CameraRecordingWriter(tmp_path / "take.camera.h5", INTRINSICS, T_BASE_CAMERA)
    camera.add(0.1, synthetic_image(0.1))
    camera.abandon()  # as after a crash: take.camera.h5.partial, complete = 0
    unfinished = ExportEpisode(0, demo, camera.partial_path, "insert")
    with pytest.raises(InvalidInputError, match="incomplete"):
        export_mcap([unfinished], out, overwrite=True)
    export_mcap([unfinished], out, overwrite=True, allow_incomplete=True)
