"""The robomimic export, read back with h5py only, against robomimic's documented dataset
structure (robomimic.github.io/docs/datasets/overview.html, "Dataset Structure")."""

import json
import math

import h5py
import numpy as np
import pytest
from numpy.testing import assert_allclose

from hrca.episodes.export_episode import ExportEpisode
from hrca.episodes.robomimic import export_robomimic, split
from hrca.episodes.synthetic import write_synthetic_episode
from hrca.errors import InvalidInputError

FPS = 20.0
DURATIONS = (1.0, 0.6, 0.8)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robomimic")
    episodes = []
    for i, duration in enumerate(DURATIONS):
        demo, camera = write_synthetic_episode(folder, f"take_{i:03d}", duration=duration, seed=i)
        episodes.append(ExportEpisode(i, demo, camera, "insert the bolt", success=i != 1))
    path = export_robomimic(episodes, folder / "dataset.hdf5", fps=FPS, image_downscale=2)
    return episodes, path


def test_the_file_has_robomimics_structure(exported):
    _, path = exported
    with h5py.File(path, "r") as f:
        data = f["data"]
        env_args = json.loads(data.attrs["env_args"])
        assert {"env_name", "type", "env_kwargs"} <= set(env_args)
        assert env_args["env_kwargs"]["control_freq"] == FPS
        assert env_args["env_kwargs"]["quaternion_order"] == "xyzw"
        demos = sorted(data, key=lambda name: int(name[5:]))
        assert demos == ["demo_0", "demo_1", "demo_2"]
        total = 0
        for name in demos:
            demo = data[name]
            n = int(demo.attrs["num_samples"])
            total += n
            assert demo["actions"].shape == (n, 7)
            assert demo["states"].shape == (n, 19)
            assert demo["rewards"].shape == (n,)
            assert demo["dones"].shape == (n,)
            for where in ("obs", "next_obs"):
                assert demo[f"{where}/robot0_eef_pos"].shape == (n, 3)
                assert demo[f"{where}/robot0_eef_quat"].shape == (n, 4)
                assert demo[f"{where}/robot0_joint_pos"].shape == (n, 6)
                assert demo[f"{where}/ft_wrench"].shape == (n, 6)
                assert demo[f"{where}/camera_image"].shape == (n, 24, 32, 3)  # downscaled by 2
                assert demo[f"{where}/camera_image"].dtype == np.uint8
        assert data.attrs["total"] == total
        train = [s.decode() for s in f["mask/train"][:]]
        valid = [s.decode() for s in f["mask/valid"][:]]
        assert train == ["demo_0", "demo_1"]
        assert valid == ["demo_2"]


def test_the_values_follow_the_demonstrations(exported):
    episodes, path = exported
    with h5py.File(path, "r") as out:
        for episode in episodes:
            with h5py.File(episode.demonstration, "r") as f:
                t = f["samples/time"][:]
                p = f["samples/T_base_tool_position"][:]
                q = f["samples/T_base_tool_quaternion"][:]
                q_command = f["samples/T_base_command_quaternion"][:]
                p_command = f["samples/T_base_command_position"][:]
            demo = out[f"data/demo_{episode.index}"]
            n = math.ceil((t[-1] - t[0]) * FPS - 1e-9) + 1
            assert demo.attrs["num_samples"] == n
            pos = demo["obs/robot0_eef_pos"][:]
            quat = demo["obs/robot0_eef_quat"][:]
            assert_allclose(pos[0], p[0], atol=1e-12)
            assert_allclose(pos[-1], p[-1], atol=1e-12)
            # robosuite's (x, y, z, w) from hrca's (w, x, y, z)
            assert_allclose(quat[0], [q[0, 1], q[0, 2], q[0, 3], q[0, 0]], atol=1e-12)
            assert_allclose(quat[-1], [*q[-1, 1:], q[-1, 0]], atol=1e-12)
            grid = t[0] + np.arange(n) / FPS
            assert_allclose(pos[:, 1], np.interp(grid, t, p[:, 1]), atol=1e-9)
            actions = demo["actions"][:]
            assert_allclose(
                actions[0], [*p_command[0], *q_command[0, 1:], q_command[0, 0]], atol=1e-12
            )
            assert_allclose(demo["states"][:, :7], np.concatenate((pos, quat), axis=1), atol=0)
            np.testing.assert_array_equal(demo["next_obs/robot0_eef_pos"][:-1], pos[1:])
            np.testing.assert_array_equal(demo["next_obs/robot0_eef_pos"][-1], pos[-1])
            rewards = demo["rewards"][:]
            assert rewards.sum() == (1.0 if episode.success else 0.0)
            assert rewards[-1] == (1.0 if episode.success else 0.0)
            dones = demo["dones"][:]
            assert dones[-1] == 1
            assert dones[:-1].sum() == 0
            assert demo.attrs["task"] == "insert the bolt"


def test_images_are_the_latest_camera_frame_downscaled(exported):
    episodes, path = exported
    episode = episodes[0]
    with h5py.File(episode.camera, "r") as f:
        frame_times = f["frames/time"][:]
        originals = f["frames/color"][:].astype(float)
    with h5py.File(episode.demonstration, "r") as f:
        t0 = f["samples/time"][0]
    with h5py.File(path, "r") as f:
        images = f["data/demo_0/obs/camera_image"][:]
    for k in (0, 5, len(images) - 1):
        source = max(np.searchsorted(frame_times, t0 + k / FPS, side="right") - 1, 0)
        block_mean = originals[source].reshape(24, 2, 32, 2, 3).mean(axis=(1, 3))
        assert_allclose(images[k], block_mean, atol=0.5)  # rounded to uint8


def test_the_split_keeps_one_episode_for_training():
    assert split(["a"], 0.1) == (["a"], [])
    assert split(["a", "b"], 0.5) == (["a"], ["b"])
    names = [f"demo_{i}" for i in range(20)]
    train, valid = split(names, 0.1)
    assert valid == ["demo_18", "demo_19"]
    assert len(train) == 18
    assert split(names, 0.0) == (names, [])


def test_without_cameras_there_is_no_image(tmp_path):
    demo, _ = write_synthetic_episode(tmp_path, "take", duration=0.5, camera_rate=None)
    path = export_robomimic([ExportEpisode(4, demo, None, "insert")], tmp_path / "d.hdf5", fps=10)
    with h5py.File(path, "r") as f:
        assert set(f["data/demo_4/obs"]) == {
            "robot0_eef_pos",
            "robot0_eef_quat",
            "robot0_joint_pos",
            "ft_wrench",
        }
        assert f["data/demo_4"].attrs["num_samples"] == 6
        assert f["data/demo_4/rewards"][:].sum() == 0  # success not known


def test_bad_input_is_refused(tmp_path):
    demo, _ = write_synthetic_episode(tmp_path, "take", duration=0.3, camera_rate=None)
    partial, _ = write_synthetic_episode(
        tmp_path, "crash", duration=0.3, camera_rate=None, complete=False
    )
    out = tmp_path / "d.hdf5"
    good = ExportEpisode(0, demo, None, "insert")
    with pytest.raises(InvalidInputError, match="no episodes"):
        export_robomimic([], out)
    with pytest.raises(InvalidInputError, match="no demonstration file"):
        export_robomimic([ExportEpisode(0, tmp_path / "none.h5", None, "insert")], out)
    with pytest.raises(InvalidInputError, match="fps"):
        export_robomimic([good], out, fps=0.0)
    with pytest.raises(InvalidInputError, match="appears twice"):
        export_robomimic([good, good], out)
    with pytest.raises(InvalidInputError, match="valid_fraction"):
        export_robomimic([good], out, valid_fraction=1.0)
    with pytest.raises(InvalidInputError, match="incomplete"):
        export_robomimic([ExportEpisode(0, partial, None, "insert")], out)
    assert not out.exists()
    export_robomimic([ExportEpisode(0, partial, None, "insert")], out, allow_incomplete=True)
    with pytest.raises(InvalidInputError, match="exists"):
        export_robomimic([good], out)
    export_robomimic([good], out, overwrite=True)
