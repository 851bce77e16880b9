"""RealSenseCamera playing back a synthetic recording: the frames it holds, aligned depth in
metres, intrinsics; and clear errors without the SDK or the file."""

import sys
import time

import numpy as np
import pytest
from realsense_recording import CX, CY, DEPTH_UNITS, FX, FY, record, synthetic_frames

from hrca.errors import DeviceError
from hrca.geometry import Pose
from hrca.hardware.realsense import RealSenseCamera


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    pytest.importorskip("pyrealsense2")
    path = tmp_path_factory.mktemp("realsense") / "synthetic.db3"
    frames = synthetic_frames(4)
    record(path, frames, (FX, FY, CX, CY))
    return path, frames


def test_playback_gives_the_recorded_frames(recording):
    path, frames = recording
    T_base_camera = Pose([0.5, 0.0, 0.8], [0.0, 1.0, 0.0, 0.0])
    with RealSenseCamera(recording=path, T_base_camera=T_base_camera, timeout=3.0) as camera:
        k = camera.intrinsics
        assert (k.width, k.height, k.fx, k.fy, k.cx, k.cy) == (640, 480, FX, FY, CX, CY)
        assert camera.depth_scale == pytest.approx(DEPTH_UNITS)
        captured = [camera.capture() for _ in frames]
        with pytest.raises(DeviceError, match="no more frames"):
            camera.capture()
        statistics = camera.statistics()
    assert statistics.delivered == len(frames)  # the frame sets the SDK mispaired are counted
    for frame, (colour, depth, stamp) in zip(captured, frames, strict=True):
        assert frame.color.dtype == np.uint8
        assert frame.color.shape == (480, 640, 3)
        np.testing.assert_array_equal(frame.color, colour)
        assert frame.depth.dtype == np.float32
        assert frame.depth.shape == (480, 640)
        # Alignment resamples: it leaves a few holes (0, invalid), and the edges of depth
        # steps may take a neighbour's value; everything else is the recorded depth.
        expected = depth.astype(np.float32) * np.float32(DEPTH_UNITS)
        valid = frame.depth > 0
        wrong = valid & ~np.isclose(frame.depth, expected, rtol=1e-6, atol=0.0)
        assert valid[depth > 0].mean() > 0.9
        assert wrong.mean() < 0.01
        assert np.all(frame.depth[:, :36] == 0.0)  # invalid stays invalid
        assert frame.time == pytest.approx(stamp / 1e3)
        assert frame.T_base_camera is T_base_camera


def test_a_playback_loses_no_frame_when_the_process_stalls_as_it_starts(recording, monkeypatch):
    """The process descheduled for longer than the whole recording (4 frames at 30 Hz) just
    after the pipeline starts, as on a loaded machine: every frame still comes, because the
    playback was not in real time from its start."""
    import pyrealsense2 as rs

    class StallingPipeline(rs.pipeline):
        def start(self, *args):
            profile = super().start(*args)
            time.sleep(0.5)
            return profile

    monkeypatch.setattr(rs, "pipeline", StallingPipeline)
    path, frames = recording
    with RealSenseCamera(recording=path, timeout=3.0) as camera:
        stamps = [camera.capture().time for _ in frames]
    assert stamps == pytest.approx([stamp / 1e3 for _, _, stamp in frames])


def test_a_missing_recording_is_a_clear_error(tmp_path):
    pytest.importorskip("pyrealsense2")
    with pytest.raises(DeviceError, match="does not exist"):
        RealSenseCamera(recording=tmp_path / "none.db3").connect()


def test_without_the_sdk_the_error_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(DeviceError, match=r"install hrca\[realsense\]"):
        RealSenseCamera().connect()
    with pytest.raises(DeviceError, match="not connected"):
        RealSenseCamera().capture()
