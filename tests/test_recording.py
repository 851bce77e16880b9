"""The demonstration file: round trip, crash safety, clear errors, readable with plain h5py."""

import ctypes
import json
import mmap
import os
import shutil
import stat
import struct
import subprocess
import sys
import textwrap
import threading
import time

import h5py
import numpy as np
import pytest

from hrca.errors import FileFormatError, FileWriteError, HrcaError, InvalidInputError
from hrca.geometry import Pose
from hrca.recording import (
    FORMAT,
    VERSION,
    DemonstrationWriter,
    RecordingBackloggedError,
    RecordingClosedError,
    read_demonstration,
)

GAINS = {"stiffness": np.array([2e3, 2e3, 2e3, 50.0, 50.0, 50.0]), "deadband_n": 0.5}
T_TOOL_SENSOR = Pose(np.array([0.0, 0.0, -0.05]), np.array([0.0, 0.0, 0.0, 1.0]))
HOLE = Pose(np.array([0.4, 0.1, 0.05]), np.array([0.9, 0.1, 0.2, 0.3]))


def writer(path, **kwargs):
    options = {
        "robot": "MELFA RV-5AS-D (sim)",
        "controller": "ktc",
        "gains": GAINS,
        "T_tool_sensor": T_TOOL_SENSOR,
        "sensor_frame": "ft",
        "notes": "test",
    }
    return DemonstrationWriter(path, **(options | kwargs))


def samples(rng, n):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    qc = rng.normal(size=(n, 4))
    qc /= np.linalg.norm(qc, axis=1, keepdims=True)
    return {
        "times": np.arange(n) * 0.0035,
        "positions": rng.normal(size=(n, 3)),
        # as Pose stores them (renormalised), so the round trip can be compared exactly
        "quaternions": np.array([Pose(quaternion=x).quaternion for x in q]),
        "joints": rng.normal(size=(n, 6)),
        "wrench_raw": rng.normal(size=(n, 6)),
        "wrench_control": rng.normal(size=(n, 6)),
        "commanded_positions": rng.normal(size=(n, 3)),
        "commanded_quaternions": np.array([Pose(quaternion=x).quaternion for x in qc]),
    }


def record(rec, data, start=0, stop=None):
    stop = len(data["times"]) if stop is None else stop
    for i in range(start, stop):
        rec.append(
            data["times"][i],
            Pose(data["positions"][i], data["quaternions"][i]),
            data["joints"][i],
            data["wrench_raw"][i],
            data["wrench_control"][i],
            Pose(data["commanded_positions"][i], data["commanded_quaternions"][i]),
        )


def test_round_trip_of_everything(tmp_path, rng):
    path = tmp_path / "demo.h5"
    data = samples(rng, 237)  # not a multiple of the block
    with writer(path, flush_every=50) as rec:
        rec.event(0.0, "start")
        record(rec, data)
        rec.event(0.3, "pedal")
        rec.set_hole(HOLE)
        rec.event(0.8, "stop")
    demo = read_demonstration(path)
    assert demo.complete
    assert len(demo) == 237
    for name, values in data.items():  # quaternions: Pose renormalises (to 1 ulp)
        np.testing.assert_allclose(getattr(demo, name), values, rtol=0, atol=1e-15, err_msg=name)
    assert demo.events == [(0.0, "start"), (0.3, "pedal"), (0.8, "stop")]
    assert demo.hole is not None
    np.testing.assert_array_equal(demo.hole.position, HOLE.position)
    np.testing.assert_allclose(demo.hole.quaternion, HOLE.quaternion, atol=1e-15)
    np.testing.assert_array_equal(demo.T_tool_sensor.position, T_TOOL_SENSOR.position)
    np.testing.assert_array_equal(demo.gains["stiffness"], GAINS["stiffness"])
    assert demo.gains["deadband_n"] == 0.5
    meta = demo.metadata
    assert meta["format"] == FORMAT
    assert meta["version"] == VERSION
    assert meta["robot"] == "MELFA RV-5AS-D (sim)"
    assert meta["controller"] == "ktc"
    assert meta["sensor_frame"] == "ft"
    assert meta["control_frame"] == "tool"
    assert meta["quaternion_order"] == "wxyz"
    assert meta["notes"] == "test"
    assert meta["created"].startswith("20")
    assert meta["closed"] >= meta["created"]


def test_hole_is_optional_and_can_be_given_at_start(tmp_path, rng):
    with writer(tmp_path / "a.h5") as rec:
        record(rec, samples(rng, 3))
    assert read_demonstration(tmp_path / "a.h5").hole is None
    with writer(tmp_path / "b.h5", T_base_hole=HOLE):
        pass
    demo = read_demonstration(tmp_path / "b.h5")
    assert demo.hole is not None
    assert len(demo) == 0


def test_readable_with_plain_h5py(tmp_path, rng):
    path = tmp_path / "demo.h5"
    with writer(path, T_base_hole=HOLE) as rec:
        record(rec, samples(rng, 120))
        rec.event(0.1, "pedal")
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "hrca.demonstration"
        assert f.attrs["version"] == 1
        assert f.attrs["quaternion_order"] == "wxyz"
        assert f.attrs["n_samples"] == 120
        assert f.attrs["complete"] == 1
        widths = {
            "time": None,
            "T_base_tool_position": 3,
            "T_base_tool_quaternion": 4,
            "joint_positions": 6,
            "wrench_sensor": 6,
            "wrench_control": 6,
            "T_base_command_position": 3,
            "T_base_command_quaternion": 4,
        }
        assert set(f["samples"]) == set(widths)
        for name, width in widths.items():
            dataset = f["samples"][name]
            assert dataset.shape == ((120,) if width is None else (120, width))
            assert dataset.dtype == np.float64
            assert "units" in dataset.attrs
        assert f["samples/wrench_sensor"].attrs["frame"] == "sensor"
        assert f["events/name"].asstr()[()].tolist() == ["pedal"]
        assert f["events/time"][()].tolist() == [0.1]
        assert f["T_base_hole/position"].shape == (1, 3)
        assert f["T_tool_sensor/quaternion"].shape == (4,)
        assert set(f["controller_gains"].attrs) == {"stiffness", "deadband_n"}


CRASH_SCRIPT = textwrap.dedent(
    """
    import os, sys
    import numpy as np
    from hrca.geometry import Pose
    from hrca.recording import DemonstrationWriter

    rec = DemonstrationWriter(
        sys.argv[1], robot="sim", controller="native", gains={"k": 1.0},
        T_tool_sensor=Pose(), sensor_frame="ft", flush_every=100,
        background=sys.argv[2] == "background",
    )
    rec.set_hole(Pose(np.array([0.4, 0.0, 0.1]), np.array([1.0, 0.0, 0.0, 0.0])))
    pose = Pose(np.array([0.3, 0.0, 0.2]), np.array([0.0, 1.0, 0.0, 0.0]))
    for i in range(1050):
        if i == 250:
            rec.event(i * 0.0035, "pedal")
        if i == 1000:
            rec.flush()  # the blocks handed to the writer thread are on disk
        rec.append(i * 0.0035, pose, np.full(6, float(i)), np.zeros(6), np.ones(6), pose)
    os._exit(1)  # dies without closing: 50 samples still in the buffer
    """
)


@pytest.mark.parametrize("mode", ["background", "synchronous"])
def test_crash_loses_nothing_already_flushed(tmp_path, mode):
    path = tmp_path / "crashed.h5"
    result = subprocess.run(
        [sys.executable, "-c", CRASH_SCRIPT, str(path), mode],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 1, result.stderr
    assert not path.exists()  # only a closed recording reaches the target
    demo = read_demonstration(tmp_path / "crashed.h5.partial")
    assert demo.complete is False
    assert len(demo) == 1000
    np.testing.assert_array_equal(demo.joints[:, 0], np.arange(1000.0))
    np.testing.assert_allclose(demo.times, np.arange(1000) * 0.0035)
    assert demo.events == [(250 * 0.0035, "pedal")]
    assert demo.hole is not None
    assert demo.metadata["controller"] == "native"


def test_copy_taken_before_close_reads_up_to_last_flush(tmp_path, rng):
    path = tmp_path / "live.h5"
    data = samples(rng, 130)
    with writer(path, flush_every=50) as rec:
        record(rec, data, 0, 100)
        rec.flush()  # (a copy taken while the writer thread writes a block may be torn)
        record(rec, data, 100)
        assert rec.partial_path == tmp_path / "live.h5.partial"
        shutil.copy(rec.partial_path, tmp_path / "copy.h5")
    demo = read_demonstration(tmp_path / "copy.h5")
    assert demo.complete is False
    assert len(demo) == 100
    np.testing.assert_array_equal(demo.joints, data["joints"][:100])
    assert read_demonstration(path).complete


def test_truncated_file_is_a_format_error(tmp_path, rng):
    path = tmp_path / "demo.h5"
    with writer(path) as rec:
        record(rec, samples(rng, 500))
    cut = tmp_path / "cut.h5"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    with pytest.raises(FileFormatError, match=r"cut\.h5"):
        read_demonstration(cut)


def test_not_hdf5_is_a_format_error(tmp_path, rng):
    path = tmp_path / "noise.h5"
    path.write_bytes(rng.integers(0, 256, size=4096, dtype=np.uint8).tobytes())
    with pytest.raises(FileFormatError, match="not a readable HDF5 file"):
        read_demonstration(path)
    with pytest.raises(FileNotFoundError):
        read_demonstration(tmp_path / "missing.h5")


@pytest.mark.parametrize(
    ("attribute", "value", "message"),
    [
        ("format", "hrca.run", "has format 'hrca.run', expected 'hrca.demonstration'"),
        ("version", 2, "has version 2 of hrca.demonstration"),
    ],
)
def test_wrong_format_or_version_is_a_format_error(tmp_path, attribute, value, message):
    path = tmp_path / "demo.h5"
    with writer(path):
        pass
    with h5py.File(path, "r+") as f:
        f.attrs[attribute] = value
    with pytest.raises(FileFormatError, match=message):
        read_demonstration(path)


def test_missing_dataset_is_a_format_error(tmp_path):
    path = tmp_path / "demo.h5"
    with writer(path):
        pass
    with h5py.File(path, "r+") as f:
        del f["samples/wrench_control"]
    with pytest.raises(FileFormatError, match="missing dataset /samples/wrench_control"):
        read_demonstration(path)


def test_nan_is_refused_and_nothing_is_written(tmp_path, rng):
    path = tmp_path / "demo.h5"
    data = samples(rng, 4)
    pose = Pose()
    with writer(path) as rec:
        record(rec, data, 0, 2)
        bad = np.zeros(6)
        bad[3] = np.nan
        with pytest.raises(InvalidInputError, match=r"wrench_control holds NaN.*index 3"):
            rec.append(1.0, pose, np.zeros(6), np.zeros(6), bad, pose)
        with pytest.raises(InvalidInputError, match="time holds NaN"):
            rec.append(float("nan"), pose, np.zeros(6), np.zeros(6), np.zeros(6), pose)
        with pytest.raises(InvalidInputError, match=r"joints must have shape \(6,\), got \(5,\)"):
            rec.append(1.0, pose, np.zeros(5), np.zeros(6), np.zeros(6), pose)
        with pytest.raises(InvalidInputError, match="tool must be a Pose"):
            rec.append(1.0, np.zeros(7), np.zeros(6), np.zeros(6), np.zeros(6), pose)
        with pytest.raises(InvalidInputError, match="time must increase"):
            rec.append(0.0, pose, np.zeros(6), np.zeros(6), np.zeros(6), pose)
        with pytest.raises(InvalidInputError, match="event name"):
            rec.event(1.0, "")
        with pytest.raises(InvalidInputError, match="event time must be finite"):
            rec.event(float("inf"), "pedal")
        assert rec.n_samples == 2
        record(rec, data, 2, 4)  # the refused samples left no trace
    demo = read_demonstration(path)
    np.testing.assert_array_equal(demo.wrench_control, data["wrench_control"])


def test_appending_after_close_is_a_clear_error(tmp_path):
    rec = writer(tmp_path / "demo.h5")
    rec.close()
    rec.close()  # idempotent
    assert rec.closed
    pose = Pose()
    with pytest.raises(RecordingClosedError, match=r"cannot append: the recording .* is closed"):
        rec.append(0.0, pose, np.zeros(6), np.zeros(6), np.zeros(6), pose)
    with pytest.raises(HrcaError, match="closed"):
        rec.event(0.0, "pedal")
    with pytest.raises(HrcaError, match="closed"):
        rec.set_hole(HOLE)


def test_bad_configuration_and_existing_file_are_refused(tmp_path):
    with pytest.raises(
        InvalidInputError, match=r"controller must be one of \['ktc', 'native', 'scripted'\]"
    ):
        writer(tmp_path / "a.h5", controller="teach")
    with pytest.raises(InvalidInputError, match=r"gains\['k'\] holds NaN"):
        writer(tmp_path / "b.h5", gains={"k": float("nan")})
    assert not (tmp_path / "a.h5").exists()
    with writer(tmp_path / "c.h5"):
        pass
    with pytest.raises(InvalidInputError, match="exists; pass overwrite=True"):
        writer(tmp_path / "c.h5")
    with writer(tmp_path / "c.h5", overwrite=True, robot="other"):
        pass
    assert read_demonstration(tmp_path / "c.h5").metadata["robot"] == "other"


KILLED_SCRIPT = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from hrca.geometry import Pose
    from hrca.recording import DemonstrationWriter

    rec = DemonstrationWriter(
        sys.argv[1], robot="killed", controller="ktc", gains={"k": 1.0},
        T_tool_sensor=Pose(), sensor_frame="ft", flush_every=50, overwrite=True,
    )
    pose = Pose(np.array([0.3, 0.0, 0.2]))
    i = 0
    while True:  # records until it is killed
        rec.append(i * 0.0035, pose, np.full(6, float(i)), np.zeros(6), np.ones(6), pose)
        i += 1
        if i == 200:
            rec.flush()
            print("recording", flush=True)
        if i > 200:
            time.sleep(0.0005)
    """
)


def test_a_killed_recording_leaves_the_old_file_intact_and_the_new_one_beside_it(tmp_path, rng):
    path = tmp_path / "good.h5"
    data = samples(rng, 120)
    with writer(path) as rec:
        record(rec, data)
    before = path.read_bytes()
    process = subprocess.Popen(
        [sys.executable, "-c", KILLED_SCRIPT, str(path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert process.stdout.readline() == "recording\n", process.stderr.read()
        process.kill()  # SIGKILL: no clean-up of any kind runs
    finally:
        process.wait(timeout=30)
        process.stdout.close()
        process.stderr.close()
    assert path.read_bytes() == before
    old = read_demonstration(path)
    assert old.complete
    assert len(old) == 120
    np.testing.assert_array_equal(old.joints, data["joints"])
    partial = read_demonstration(tmp_path / "good.h5.partial")
    assert partial.complete is False
    assert partial.metadata["robot"] == "killed"
    assert len(partial) >= 200
    np.testing.assert_array_equal(partial.joints[:, 0], np.arange(float(len(partial))))


def test_a_recording_replaces_the_old_file_only_when_closed(tmp_path, rng):
    path = tmp_path / "good.h5"
    with writer(path) as rec:
        record(rec, samples(rng, 10))
    with writer(path, overwrite=True, robot="new") as rec:
        record(rec, samples(rng, 20))
        assert read_demonstration(path).metadata["robot"] == "MELFA RV-5AS-D (sim)"
    assert read_demonstration(path).metadata["robot"] == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.h5"]

    def teach_and_fail():
        with writer(path, overwrite=True) as rec:
            record(rec, samples(rng, 30))
            raise RuntimeError("teaching failed")

    with pytest.raises(RuntimeError, match="teaching failed"):
        teach_and_fail()
    assert read_demonstration(path).metadata["robot"] == "new"  # the old file is intact
    unfinished = read_demonstration(tmp_path / "good.h5.partial")
    assert unfinished.complete is False
    assert len(unfinished) == 30


def test_a_partial_file_left_behind_is_replaced_only_with_overwrite(tmp_path, rng, caplog):
    path = tmp_path / "demo.h5"
    rec = writer(path)
    record(rec, samples(rng, 5))
    rec.abandon()
    assert not path.exists()
    with pytest.raises(InvalidInputError, match=r"demo\.h5\.partial exists, left by a recording"):
        writer(path)
    with caplog.at_level("WARNING", logger="hrca.recording"), writer(path, overwrite=True):
        pass
    assert "replacing" in caplog.text
    assert "demo.h5.partial" in caplog.text
    assert read_demonstration(path).complete
    assert not (tmp_path / "demo.h5.partial").exists()


def test_a_target_that_is_not_a_regular_file_is_refused(tmp_path):
    folder = tmp_path / "folder.h5"
    folder.mkdir()
    with pytest.raises(InvalidInputError, match=r"folder\.h5 is a directory, not a file"):
        writer(folder, overwrite=True)
    fifo = tmp_path / "fifo.h5"
    os.mkfifo(fifo)
    with pytest.raises(InvalidInputError, match=r"fifo\.h5 is a FIFO \(named pipe\), not a file"):
        writer(fifo, overwrite=True)
    assert folder.is_dir()
    assert stat.S_ISFIFO(fifo.stat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo.h5", "folder.h5"]


def test_a_symbolic_link_is_followed(tmp_path, rng):
    (tmp_path / "real").mkdir()
    link = tmp_path / "link.h5"
    link.symlink_to(tmp_path / "real" / "demo.h5")
    with writer(link) as rec:
        record(rec, samples(rng, 4))
    assert link.is_symlink()
    assert len(read_demonstration(tmp_path / "real" / "demo.h5")) == 4


@pytest.mark.parametrize(
    ("dataset", "value", "message"),
    [
        (
            "samples/T_base_tool_quaternion",
            [2.0, 0.0, 0.0, 0.0],
            r"/samples/T_base_tool_quaternion\[1\] must be a unit quaternion .* norm 2$",
        ),
        (
            "samples/T_base_command_quaternion",
            [0.0, 0.0, 0.0, 0.0],
            r"/samples/T_base_command_quaternion\[1\] must be a unit quaternion .* norm 0$",
        ),
        ("T_tool_sensor/quaternion", [0.0, 3.0, 0.0, 0.0], r"/T_tool_sensor/quaternion must be"),
        ("T_base_hole/quaternion", [1.1, 0.0, 0.0, 0.0], r"/T_base_hole/quaternion must be"),
    ],
)
def test_non_unit_quaternions_in_a_file_are_refused(tmp_path, rng, dataset, value, message):
    path = tmp_path / "demo.h5"
    with writer(path, T_base_hole=HOLE) as rec:
        record(rec, samples(rng, 3))
    with h5py.File(path, "r+") as f:
        if dataset.startswith("samples/"):
            f[dataset][1] = value
        elif dataset.startswith("T_base_hole"):
            f[dataset][0] = value
        else:
            f[dataset][()] = value
    with pytest.raises(FileFormatError, match=message):
        read_demonstration(path)


def test_quaternions_off_by_float_drift_are_normalised_with_a_warning(tmp_path, rng, caplog):
    path = tmp_path / "demo.h5"
    with writer(path) as rec:
        record(rec, samples(rng, 3))
    with h5py.File(path, "r+") as f:
        f["samples/T_base_tool_quaternion"][2] = [1.0 + 2e-4, 0.0, 0.0, 0.0]
    with caplog.at_level("WARNING", logger="hrca.validation"):
        demo = read_demonstration(path)
    np.testing.assert_allclose(demo.quaternions[2], [1.0, 0.0, 0.0, 0.0], rtol=0, atol=1e-15)
    assert "T_base_tool_quaternion: normalised 1 quaternion(s)" in caplog.text


@pytest.mark.parametrize("background", [True, False])
def test_a_full_disk_stops_the_recording_before_it_breaks_the_file(
    tmp_path, rng, monkeypatch, background
):
    import hrca.recording as recording

    data = samples(rng, 50)
    path = tmp_path / "demo.h5"
    rec = writer(path, flush_every=10, background=background)
    record(rec, data, 0, 20)
    rec.flush()
    assert rec.durable == 20
    monkeypatch.setattr(recording, "_room", lambda path: 1000)  # the disk fills up

    def fill_a_block():
        record(rec, data, 20, 30)  # without the thread: raised by the append that fills it
        rec.flush()  # with it: by the next call

    with pytest.raises(FileWriteError, match=r"almost\) full.*first 20 samples are on disk"):
        fill_a_block()
    with pytest.raises(FileWriteError):  # and stays refused, saying the same
        record(rec, data, 30, 31)
    rec.abandon()
    back = read_demonstration(rec.partial_path)
    assert len(back) == 20
    np.testing.assert_array_equal(back.times, data["times"][:20])


@pytest.mark.parametrize("background", [True, False])
def test_a_failed_write_is_a_file_write_error_and_keeps_what_is_on_disk(tmp_path, rng, background):
    data = samples(rng, 30)
    rec = writer(tmp_path / "demo.h5", flush_every=10, background=background)
    record(rec, data, 0, 10)
    rec.flush()

    def refuse(block):
        raise OSError(28, "No space left on device")

    rec._sink._write_buffer = refuse

    def fill_a_block():
        record(rec, data, 10, 20)
        rec.flush()

    with pytest.raises(FileWriteError, match="No space left on device"):
        fill_a_block()
    assert rec.durable == 10
    rec.abandon()
    assert len(read_demonstration(rec.partial_path)) == 10


def test_a_damaged_copy_of_an_unfinished_recording_is_refused_at_once(tmp_path, rng):
    # Found by fuzz/demonstration.py: a file whose writer died opens only as a SWMR reader,
    # which retried a metadata block with a bad checksum 100 times with growing waits.
    with writer(tmp_path / "live.h5", flush_every=10) as rec:
        record(rec, samples(rng, 20))
        data = bytearray(rec.partial_path.read_bytes())  # the writer's flag still set
    header = data.index(b"OHDR")  # the first object header (v2: checksummed)
    data[header + 6] ^= 0xFF
    (tmp_path / "damaged.h5").write_bytes(data)
    with pytest.raises(FileFormatError, match=r"damaged\.h5.*checksum"):
        read_demonstration(tmp_path / "damaged.h5")


def test_the_swmr_reader_tries_each_metadata_read_twice():
    from hrca.recording import _SWMR_READ_ATTEMPTS, _loaded_hdf5, _swmr_file_access

    library = _loaded_hdf5()
    assert library is not None, "h5py's libhdf5 is not found in /proc/self/maps"
    get_attempts = library.H5Pget_metadata_read_attempts
    get_attempts.argtypes = [ctypes.c_int64, ctypes.POINTER(ctypes.c_uint)]
    attempts = ctypes.c_uint(0)
    assert get_attempts(_swmr_file_access().id, ctypes.byref(attempts)) >= 0
    assert attempts.value == _SWMR_READ_ATTEMPTS == 2


# -- the writer thread ----------------------------------------------------------------------


def writer_threads():
    return [t for t in threading.enumerate() if t.name.startswith("hrca-recording")]


def test_blocks_are_written_on_the_writer_thread_while_the_loop_appends(tmp_path, rng, monkeypatch):
    import hrca.recording as recording

    writes = []
    append_rows = recording._append_rows

    def watched(dataset_id, start, values):
        writes.append(threading.current_thread())
        append_rows(dataset_id, start, values)

    monkeypatch.setattr(recording, "_append_rows", watched)
    data = samples(rng, 1003)
    durable = []
    with writer(tmp_path / "demo.h5", flush_every=10, queue_blocks=3) as rec:
        (thread,) = writer_threads()
        assert thread.daemon
        for i in range(1003):
            record(rec, data, i, i + 1)
            durable.append(rec.durable)
            if i % 250 == 0:
                rec.event(data["times"][i], f"step {i}")
            if i == 500:
                rec.set_hole(HOLE)
        assert rec.n_samples == 1003
    assert durable == sorted(durable)  # it only grows, and never past what was appended
    assert all(d <= i + 1 for i, d in enumerate(durable))
    assert durable[-1] > 0
    assert set(writes) == {thread}  # never the loop's thread
    assert not thread.is_alive()
    demo = read_demonstration(tmp_path / "demo.h5")
    assert demo.complete
    for name, values in data.items():
        np.testing.assert_allclose(getattr(demo, name), values, rtol=0, atol=1e-15, err_msg=name)
    assert demo.events == [(data["times"][i], f"step {i}") for i in (0, 250, 500, 750, 1000)]
    assert demo.hole is not None
    np.testing.assert_array_equal(demo.hole.position, HOLE.position)


def test_flush_waits_until_everything_recorded_is_on_disk(tmp_path, rng):
    data = samples(rng, 37)
    with writer(tmp_path / "demo.h5", flush_every=10) as rec:
        record(rec, data)
        rec.event(0.05, "pedal")
        rec.flush()
        assert rec.durable == rec.n_samples == 37
        shutil.copy(rec.partial_path, tmp_path / "copy.h5")  # nothing is being written now
    copy = read_demonstration(tmp_path / "copy.h5")
    assert copy.complete is False
    np.testing.assert_array_equal(copy.joints, data["joints"])
    assert copy.events == [(0.05, "pedal")]


def slow_sink(rec, gate):
    """Make `rec`'s writer thread wait for `gate` before each block it writes."""
    write = rec._sink._write_buffer

    def slow(block):
        gate.wait()
        write(block)

    rec._sink._write_buffer = slow


def test_a_full_queue_is_an_error_and_nothing_is_lost_silently(tmp_path, rng):
    data = samples(rng, 100)
    rec = writer(tmp_path / "demo.h5", flush_every=5, queue_blocks=2, backlog_wait=0.01)
    gate = threading.Event()
    slow_sink(rec, gate)  # the disk stalls
    appended = []

    def loop():
        for i in range(100):
            record(rec, data, i, i + 1)
            appended.append(i)

    with pytest.raises(RecordingBackloggedError) as raised:
        loop()
    kept = raised.value.kept
    i = len(appended)
    assert kept == i == rec.n_samples  # the sample that raised is not recorded, all before are
    assert kept in (14, 19)  # 2 blocks queued, and maybe one in the thread's hands
    assert raised.value.durable == rec.durable == 0
    assert isinstance(raised.value, FileWriteError)
    assert f"0 samples are on disk, the other {kept} of the {kept} recorded" in str(raised.value)
    with pytest.raises(RecordingBackloggedError):  # and stays refused
        record(rec, data, i, i + 1)
    gate.set()  # the disk comes back
    rec.close()
    assert not writer_threads()
    demo = read_demonstration(tmp_path / "demo.h5")
    assert demo.complete
    assert len(demo) == kept
    np.testing.assert_array_equal(demo.joints, data["joints"][:kept])


def test_a_backlogged_recording_abandoned_keeps_every_sample_recorded(tmp_path, rng):
    data = samples(rng, 100)
    gate = threading.Event()

    def teach():
        with writer(tmp_path / "demo.h5", flush_every=5, queue_blocks=1, backlog_wait=0) as rec:
            slow_sink(rec, gate)
            try:
                record(rec, data)
            finally:
                gate.set()

    with pytest.raises(RecordingBackloggedError) as raised:
        teach()
    assert not writer_threads()
    demo = read_demonstration(tmp_path / "demo.h5.partial")
    assert demo.complete is False
    assert len(demo) == raised.value.kept
    np.testing.assert_array_equal(demo.times, data["times"][: raised.value.kept])


def wait_for(condition):
    for _ in range(2000):  # up to 10 s: the writer thread's turn
        if condition():
            return
        time.sleep(0.005)
    raise AssertionError("the writer thread did not get there")


def test_a_write_failure_on_the_thread_surfaces_on_the_next_append(tmp_path, rng, monkeypatch):
    import hrca.recording as recording

    data = samples(rng, 40)
    rec = writer(tmp_path / "demo.h5", flush_every=10)
    record(rec, data, 0, 10)
    rec.flush()
    monkeypatch.setattr(recording, "_room", lambda path: 1000)  # the disk fills up
    record(rec, data, 10, 20)  # hands a block over: its write fails on the thread
    wait_for(lambda: rec._sink.failure is not None)
    with pytest.raises(FileWriteError, match=r"almost\) full.*first 10 samples are on disk"):
        record(rec, data, 20, 21)
    assert rec.durable == 10
    with pytest.raises(FileWriteError, match="first 10 samples"):  # and every later call
        rec.flush()
    with pytest.raises(FileWriteError, match="first 10 samples"):
        rec.close()  # it cannot be completed: left at the partial name
    assert rec.closed
    assert not writer_threads()
    rec.abandon()  # a no-op now
    assert not (tmp_path / "demo.h5").exists()
    back = read_demonstration(rec.partial_path)
    assert back.complete is False
    np.testing.assert_array_equal(back.times, data["times"][:10])


def test_abandon_after_a_failure_on_the_thread_stops_it(tmp_path, rng):
    rec = writer(tmp_path / "demo.h5", flush_every=10)

    def refuse(block):
        raise OSError(28, "No space left on device")

    rec._sink._write_buffer = refuse
    record(rec, samples(rng, 10))
    wait_for(lambda: rec._sink.failure is not None)
    rec.abandon()  # quiet: the failure was reported (or will be, to no one)
    assert rec.closed
    assert not writer_threads()
    assert len(read_demonstration(rec.partial_path)) == 0


def test_the_thread_is_gone_after_close_abandon_and_the_with_block(tmp_path, rng):
    data = samples(rng, 20)
    first = writer(tmp_path / "a.h5")
    second = writer(tmp_path / "b.h5")
    assert len(writer_threads()) == 2
    record(first, data)
    first.close()
    second.abandon()
    assert not writer_threads()
    threads = []

    def teach_and_fail():
        with writer(tmp_path / "c.h5"):
            threads.extend(writer_threads())
            raise RuntimeError("teaching failed")

    with pytest.raises(RuntimeError):
        teach_and_fail()
    assert len(threads) == 1
    assert not writer_threads()
    with writer(tmp_path / "d.h5", background=False) as rec:  # the synchronous mode has none
        assert not writer_threads()
        record(rec, data)
        assert rec.durable == 0  # 20 < a block
    assert len(read_demonstration(tmp_path / "d.h5")) == 20


DROPPED_SCRIPT = textwrap.dedent(
    """
    import gc, sys, threading
    import numpy as np
    from hrca.geometry import Pose
    from hrca.recording import DemonstrationWriter

    def start(path):
        rec = DemonstrationWriter(
            path, robot="dropped", controller="ktc", gains={}, T_tool_sensor=Pose(),
            sensor_frame="ft", flush_every=50,
        )
        for i in range(120):
            rec.append(i * 0.0035, Pose(), np.full(6, float(i)), np.zeros(6), np.zeros(6), Pose())
        return rec

    start(sys.argv[1])  # dropped at once, never closed
    gc.collect()
    print(threading.active_count(), flush=True)
    kept = start(sys.argv[2])  # still referenced when the interpreter exits
    """
)


def test_a_writer_dropped_unclosed_stops_its_thread_and_the_interpreter_exits(tmp_path):
    dropped, kept = tmp_path / "dropped.h5", tmp_path / "kept.h5"
    result = subprocess.run(
        [sys.executable, "-c", DROPPED_SCRIPT, str(dropped), str(kept)],
        capture_output=True,
        text=True,
        timeout=60,  # a writer thread that kept it alive would hang it
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["1"]  # only the main thread is left
    for path in (dropped, kept):  # the blocks handed over are written, the rest lost
        demo = read_demonstration(path.with_name(path.name + ".partial"))
        assert demo.complete is False
        assert len(demo) == 100
        np.testing.assert_array_equal(demo.joints[:, 0], np.arange(100.0))


PACED_SCRIPT = textwrap.dedent(
    """
    import mmap, struct, sys, time
    import numpy as np
    from hrca.geometry import Pose
    from hrca.recording import DemonstrationWriter

    rec = DemonstrationWriter(
        sys.argv[1], robot="killed", controller="ktc", gains={}, T_tool_sensor=Pose(),
        sensor_frame="ft", flush_every=int(sys.argv[3]), queue_blocks=int(sys.argv[4]),
    )
    with open(sys.argv[2], "r+b") as handle:
        counter = mmap.mmap(handle.fileno(), 8)
    pose = Pose(np.array([0.3, 0.0, 0.2]))
    begin = time.perf_counter()
    i = 0
    while True:  # a 3.5 ms control loop, recording until it is killed
        left = begin + i * 0.0035 - time.perf_counter()
        if left > 0:
            time.sleep(left)
        rec.append(i * 0.0035, pose, np.full(6, float(i)), np.zeros(6), np.ones(6), pose)
        i += 1
        struct.pack_into("q", counter, 0, i)  # appended so far, for the parent to read
    """
)


def test_a_recording_killed_at_pace_loses_at_most_its_bound(tmp_path, rng):
    flush_every, queue_blocks = 25, 1
    path, counter = tmp_path / "killed.h5", tmp_path / "counter"
    counter.write_bytes(bytes(8))
    process = subprocess.Popen(
        [
            sys.executable,
            "-c",
            PACED_SCRIPT,
            str(path),
            str(counter),
            str(flush_every),
            str(queue_blocks),
        ],
        stderr=subprocess.PIPE,
    )
    try:
        with counter.open("rb") as handle:
            appended = mmap.mmap(handle.fileno(), 8, access=mmap.ACCESS_READ)
            wait_for(lambda: struct.unpack("q", appended[:8])[0] >= 300 or process.poll())
            assert process.poll() is None, process.stderr.read()
            time.sleep(rng.uniform(0.0, flush_every * 0.0035))  # anywhere in a block
            process.kill()  # SIGKILL: no clean-up of any kind runs
            process.wait(timeout=30)
            n = struct.unpack("q", appended[:8])[0]
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=30)
        process.stderr.close()
    demo = read_demonstration(path.with_name("killed.h5.partial"))
    assert demo.complete is False
    on_disk = len(demo)
    # A prefix of what was appended (the append under way when it died may have handed over
    # a block before it could count itself) ...
    assert on_disk <= n + 1
    np.testing.assert_array_equal(demo.joints[:, 0], np.arange(float(on_disk)))
    np.testing.assert_allclose(demo.times, np.arange(on_disk) * 0.0035, rtol=0, atol=1e-12)
    # ... losing at most the samples not handed over (< one block) and the blocks handed over
    # but not flushed: the one being written and those queued (DemonstrationWriter's Notes).
    assert n - on_disk <= (queue_blocks + 2) * flush_every - 1
    assert on_disk % flush_every == 0


# -- calibration ----------------------------------------------------------------------------

CALIBRATION = {
    "tool_load": {"mass_kg": 0.82, "com_m": [0.0, 0.0, 0.041], "date": "2026-12-18"},
    "sensor_bias": {"wrench": [0.1, -0.2, 0.3, 0.0, 0.01, 0.0], "date": "2026-12-22T09:12Z"},
    "camera_extrinsics": {"T_base_camera": [0.6, 0.0, 0.8, 0.0, 1.0, 0.0, 0.0], "date": None},
    "notes": "tared at the start of the shift — ü",
}


def test_the_calibration_is_recorded_and_read_back(tmp_path):
    with writer(tmp_path / "demo.h5", calibration=CALIBRATION):
        pass
    demo = read_demonstration(tmp_path / "demo.h5")
    assert demo.calibration == CALIBRATION
    assert "calibration" not in demo.metadata  # (once: in its own field)
    with h5py.File(tmp_path / "demo.h5", "r") as f:  # plain JSON text to any HDF5 reader
        assert json.loads(f.attrs["calibration"]) == CALIBRATION
    with writer(tmp_path / "none.h5"):
        pass
    with h5py.File(tmp_path / "none.h5", "r") as f:
        assert f.attrs["calibration"] == ""
    assert read_demonstration(tmp_path / "none.h5").calibration is None


def test_a_file_without_the_calibration_attribute_still_reads(tmp_path, rng):
    data = samples(rng, 60)
    with writer(tmp_path / "demo.h5", calibration=CALIBRATION) as rec:
        record(rec, data)
    with h5py.File(tmp_path / "demo.h5", "r+") as f:  # as version 1 files were written before
        del f.attrs["calibration"]
    demo = read_demonstration(tmp_path / "demo.h5")
    assert demo.calibration is None
    assert demo.metadata["version"] == 1
    np.testing.assert_array_equal(demo.joints, data["joints"])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"tool_load": ', r"demo\.h5: the root attribute 'calibration' is not valid JSON"),
        ("[1, 2]", r"'calibration' must hold a JSON object, got list"),
        ("[" * 100_000 + "]" * 100_000, r"'calibration' is not valid JSON"),
    ],
)
def test_a_broken_calibration_is_a_format_error(tmp_path, text, message):
    with writer(tmp_path / "demo.h5", calibration=CALIBRATION):
        pass
    with h5py.File(tmp_path / "demo.h5", "r+") as f:
        f.attrs["calibration"] = text
    with pytest.raises(FileFormatError, match=message):
        read_demonstration(tmp_path / "demo.h5")


@pytest.mark.parametrize(
    ("calibration", "message"),
    [
        ({"bias": np.zeros(6)}, r"calibration must be JSON-serialisable: .*ndarray"),
        ({"bias": float("nan")}, "calibration must be JSON-serialisable"),
        ({1: "a"}, "calibration must be a mapping of str to JSON values"),
        ("tool load 0.8 kg", "calibration must be a mapping"),
    ],
)
def test_a_calibration_that_is_not_json_is_refused(tmp_path, calibration, message):
    with pytest.raises(InvalidInputError, match=message):
        writer(tmp_path / "demo.h5", calibration=calibration)
    assert not list(tmp_path.iterdir())
