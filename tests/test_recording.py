"""The demonstration file: round trip, crash safety, clear errors, readable with plain h5py."""

import ctypes
import os
import shutil
import stat
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from hrca.errors import FileFormatError, FileWriteError, HrcaError, InvalidInputError
from hrca.geometry import Pose
from hrca.recording import (
    FORMAT,
    VERSION,
    DemonstrationWriter,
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
    )
    rec.set_hole(Pose(np.array([0.4, 0.0, 0.1]), np.array([1.0, 0.0, 0.0, 0.0])))
    pose = Pose(np.array([0.3, 0.0, 0.2]), np.array([0.0, 1.0, 0.0, 0.0]))
    for i in range(1050):
        if i == 250:
            rec.event(i * 0.0035, "pedal")
        rec.append(i * 0.0035, pose, np.full(6, float(i)), np.zeros(6), np.ones(6), pose)
    os._exit(1)  # dies without closing: 50 samples still in the buffer
    """
)


def test_crash_loses_nothing_already_flushed(tmp_path):
    path = tmp_path / "crashed.h5"
    result = subprocess.run(
        [sys.executable, "-c", CRASH_SCRIPT, str(path)], capture_output=True, text=True, check=False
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
        record(rec, data)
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


def test_a_full_disk_stops_the_recording_before_it_breaks_the_file(tmp_path, rng, monkeypatch):
    import hrca.recording as recording

    data = samples(rng, 50)
    path = tmp_path / "demo.h5"
    rec = writer(path, flush_every=10)
    record(rec, data, 0, 20)
    assert rec.durable == 20
    monkeypatch.setattr(recording, "_room", lambda path: 1000)  # the disk fills up
    with pytest.raises(FileWriteError, match=r"almost\) full.*first 20 samples are on disk"):
        record(rec, data, 20, 30)
    with pytest.raises(FileWriteError):  # and stays refused, saying the same
        record(rec, data, 30, 31)
    rec.abandon()
    back = read_demonstration(rec.partial_path)
    assert len(back) == 20
    np.testing.assert_array_equal(back.times, data["times"][:20])


def test_a_failed_write_is_a_file_write_error_and_keeps_what_is_on_disk(tmp_path, rng):
    data = samples(rng, 30)
    rec = writer(tmp_path / "demo.h5", flush_every=10)
    record(rec, data, 0, 10)

    def refuse():
        raise OSError(28, "No space left on device")

    rec._write_buffer = refuse
    with pytest.raises(FileWriteError, match="No space left on device"):
        record(rec, data, 10, 20)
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
