"""The camera recording beside a demonstration: round trip, crash safety, bad input, bad files."""

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from numpy.testing import assert_allclose

from hrca.devices import CameraIntrinsics
from hrca.episodes.camera_recording import (
    CameraRecordingClosedError,
    CameraRecordingWriter,
    camera_path,
    read_camera_recording,
)
from hrca.episodes.synthetic import synthetic_depth, synthetic_image, write_synthetic_episode
from hrca.errors import FileFormatError, InvalidInputError
from hrca.geometry import Pose

INTRINSICS = CameraIntrinsics(
    width=64, height=48, fx=61.0, fy=60.5, cx=31.0, cy=24.0, distortion=(0.1, -0.2, 0.0, 0.001, 0.0)
)
T_BASE_CAMERA = Pose([0.4, 0.1, 0.9], [0.0, 1.0, 0.0, 0.0])


def test_camera_path_is_beside_the_demonstration():
    assert camera_path("/data/take_001.h5") == Path("/data/take_001.camera.h5")
    assert camera_path("take") == Path("take.camera.h5")


@pytest.mark.parametrize("with_depth", [True, False])
def test_frames_read_back_as_written(tmp_path, with_depth):
    path = tmp_path / "take.camera.h5"
    times = [0.0, 0.25, 0.5, 1.0]
    with CameraRecordingWriter(path, INTRINSICS, T_BASE_CAMERA) as writer:
        for t in times:
            writer.add(t, synthetic_image(t), synthetic_depth(t) if with_depth else None)
        assert writer.n_frames == len(times)
    assert not Path(str(path) + ".partial").exists()
    recording = read_camera_recording(path)
    assert recording.complete
    assert len(recording) == 4
    np.testing.assert_array_equal(recording.times, times)
    np.testing.assert_array_equal(recording.color, [synthetic_image(t) for t in times])
    assert recording.color.dtype == np.uint8
    if with_depth:
        np.testing.assert_array_equal(recording.depth, [synthetic_depth(t) for t in times])
        assert recording.depth.dtype == np.float32
    else:
        assert recording.depth is None
    assert recording.intrinsics == INTRINSICS
    assert_allclose(recording.T_base_camera.position, T_BASE_CAMERA.position, atol=1e-15)
    assert_allclose(recording.T_base_camera.quaternion, T_BASE_CAMERA.quaternion, atol=1e-15)
    assert recording.metadata["format"] == "hrca.camera_recording"
    assert recording.metadata["closed"]


def test_the_file_is_plain_hdf5(tmp_path):
    path = tmp_path / "take.camera.h5"
    with CameraRecordingWriter(path, INTRINSICS, T_BASE_CAMERA) as writer:
        writer.add(0.1, synthetic_image(0.1))
    with h5py.File(path, "r") as f:
        n = int(f.attrs["n_frames"])
        assert n == 1
        assert f["frames/color"].chunks == (1, 48, 64, 3)
        assert f["frames/color"].compression == "gzip"
        np.testing.assert_array_equal(f["frames/color"][0], synthetic_image(0.1))
        assert f["intrinsics"].attrs["fx"] == 61.0


def test_an_exception_leaves_the_partial_file_readable(tmp_path):
    path = tmp_path / "take.camera.h5"
    writer = CameraRecordingWriter(path, INTRINSICS, T_BASE_CAMERA)

    def record_then_fail():
        with writer:
            writer.add(0.0, synthetic_image(0.0))
            writer.add(0.5, synthetic_image(0.5))
            raise RuntimeError("the cell stopped")

    with pytest.raises(RuntimeError):
        record_then_fail()
    assert not path.exists()
    recording = read_camera_recording(Path(str(path) + ".partial"))
    assert not recording.complete
    assert len(recording) == 2
    with pytest.raises(CameraRecordingClosedError):
        writer.add(1.0, synthetic_image(1.0))


def test_a_killed_writer_leaves_every_frame_added(tmp_path):
    """A process that dies (os._exit: no close, no HDF5 cleanup) mid-recording."""
    path = tmp_path / "take.camera.h5"
    script = f"""
import os
from hrca.devices import CameraIntrinsics
from hrca.episodes.camera_recording import CameraRecordingWriter
from hrca.episodes.synthetic import synthetic_image, synthetic_depth
from hrca.geometry import Pose
w = CameraRecordingWriter({str(path)!r}, CameraIntrinsics(64, 48, 60.0, 60.0, 31.5, 23.5), Pose())
for k in range(3):
    w.add(0.2 * k, synthetic_image(0.2 * k), synthetic_depth(0.2 * k))
os._exit(3)
"""
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, timeout=60)
    assert result.returncode == 3, result.stderr.decode()
    recording = read_camera_recording(Path(str(path) + ".partial"))
    assert not recording.complete
    assert len(recording) == 3
    np.testing.assert_array_equal(recording.color[2], synthetic_image(0.4))
    np.testing.assert_array_equal(recording.depth[1], synthetic_depth(0.2))


def test_bad_frames_are_refused_and_not_recorded(tmp_path):
    path = tmp_path / "take.camera.h5"
    with CameraRecordingWriter(path, INTRINSICS, T_BASE_CAMERA) as writer:
        writer.add(0.0, synthetic_image(0.0), synthetic_depth(0.0))
        with pytest.raises(InvalidInputError, match=r"\(48, 64, 3\) uint8"):
            writer.add(0.1, synthetic_image(0.1)[:40])
        with pytest.raises(InvalidInputError, match="uint8"):
            writer.add(0.1, synthetic_image(0.1).astype(float))
        with pytest.raises(InvalidInputError, match="increase"):
            writer.add(0.0, synthetic_image(0.0), synthetic_depth(0.0))
        with pytest.raises(InvalidInputError, match="every frame"):
            writer.add(0.2, synthetic_image(0.2))
        with pytest.raises(InvalidInputError, match="finite"):
            writer.add(0.2, synthetic_image(0.2), np.full((48, 64), np.nan))
        with pytest.raises(InvalidInputError, match="number"):
            writer.add("soon", synthetic_image(0.2))
    assert len(read_camera_recording(path)) == 1
    with pytest.raises(InvalidInputError, match="exists"):
        CameraRecordingWriter(path, INTRINSICS, T_BASE_CAMERA)
    with pytest.raises(InvalidInputError, match="CameraIntrinsics"):
        CameraRecordingWriter(tmp_path / "x.camera.h5", (64, 48), T_BASE_CAMERA)


def test_bad_files_are_refused_clearly(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_camera_recording(tmp_path / "none.camera.h5")
    text = tmp_path / "text.camera.h5"
    text.write_text("not HDF5")
    with pytest.raises(FileFormatError, match="not a readable HDF5"):
        read_camera_recording(text)
    demo, _ = write_synthetic_episode(tmp_path, "take", duration=0.1, camera_rate=None)
    with pytest.raises(FileFormatError, match=r"expected 'hrca\.camera_recording'"):
        read_camera_recording(demo)
    path = tmp_path / "take.camera.h5"
    with CameraRecordingWriter(path, INTRINSICS, T_BASE_CAMERA) as writer:
        writer.add(0.0, synthetic_image(0.0))
    with h5py.File(path, "r+") as f:
        f.attrs["version"] = np.int64(2)
    with pytest.raises(FileFormatError, match="version 2"):
        read_camera_recording(path)
    with h5py.File(path, "r+") as f:
        f.attrs["version"] = np.int64(1)
        del f["frames/time"]
    with pytest.raises(FileFormatError, match="missing dataset /frames/time"):
        read_camera_recording(path)
