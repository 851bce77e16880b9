"""Data-parallel training of the hole detector: two gloo processes under torchrun on the CPU
(`hrca.vision.train` with `hrca.vision.distributed`)."""

import json
import os
import subprocess

import numpy as np
import pytest
import torch
from PIL import Image
from typer.testing import CliRunner

from hrca.cli import app
from hrca.errors import InvalidInputError
from hrca.vision.augmentation import Augment
from hrca.vision.distributed import World, torchrun_command
from hrca.vision.labelme import Annotation, Shape, write_labelme
from hrca.vision.model import ModelConfig, build_model, load_model
from hrca.vision.train import TrainConfig, train

FRAMES, SIDE, CROP = 4, 80, 64
#: A small light model: the MobileNetV3 backbone with narrow FPN and heads.
TINY = {
    "fpn_channels": 16,
    "box_representation": 32,
    "mask_channels": 16,
    "mask_layers": 1,
    "box_samples": 16,
}
#: One crop per process and step, 2 steps: 2 processes × 2 steps × 1 = the 4 frames (an epoch).
RUN = {
    "steps": 2,
    "batch_size": 1,
    "warmup": 0,
    "threads": 1,
    "checkpoint_every": 0,
    "seed": 3,
    "sampling": "epochs",
}
#: Parameters [~1] after 2 AdamW steps of 1e-3 (each moves a parameter by up to ~1e-3):
#: the all-reduce (gloo) and the accumulation in one process may round the sum of the two
#: shards' gradients differently; 1e-6 is a thousandth of a step.
TOLERANCE = 1e-6


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """4 labelme frames of 80 × 80 px: grey noise with two dark round holes each."""
    out = tmp_path_factory.mktemp("frames")
    rng = np.random.default_rng(0)
    angles = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    v, u = np.mgrid[:SIDE, :SIDE] + 0.5  # pixel centres
    for k in range(FRAMES):
        image = rng.normal(150.0, 12.0, (SIDE, SIDE, 3))
        shapes = []
        for hole in range(2):
            centre, radius = rng.uniform(14, SIDE - 14, 2), rng.uniform(5.0, 8.0)
            image[np.hypot(u - centre[0], v - centre[1]) < radius] = 35.0
            points = centre + radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
            shapes.append(Shape("hole", points, group_id=hole))
        Image.fromarray(np.clip(image, 0, 255).astype(np.uint8)).save(out / f"{k:05d}.png")
        annotation = Annotation(f"{k:05d}.png", SIDE, SIDE, tuple(shapes))
        write_labelme(out / f"{k:05d}.json", annotation)
    return out


@pytest.fixture(scope="module")
def ddp(frames, tmp_path_factory):
    """`torchrun --standalone --nproc-per-node 2 -m hrca.vision.train` on the frames (gloo:
    no GPU); the output folder and the launcher's result."""
    out = tmp_path_factory.mktemp("ddp")
    (out / "tiny.json").write_text(json.dumps(TINY))
    arguments = [
        *("--data", str(frames), "--out", str(out / "ddp"), f"--crop={CROP}"),
        *("--model-config", str(out / "tiny.json"), "--trace", str(out)),
        *(f"--{k.replace('_', '-')}={v}" for k, v in RUN.items()),
    ]
    command = torchrun_command(2, "hrca.vision.train", arguments)
    # gloo over the loopback; one thread per process on the 2 cores, idle threads asleep.
    env = os.environ | {"GLOO_SOCKET_IFNAME": "lo", "OMP_WAIT_POLICY": "PASSIVE"}
    result = subprocess.run(
        command, capture_output=True, text=True, env=env, timeout=400, check=False
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-6000:]
    return out, result


def _one_process(frames, out, **change):
    """The trace of a training in this process, `RUN` with `change`."""
    config = TrainConfig(**(RUN | change), augment=Augment(crop=CROP))
    train([frames], out / "one", config, ModelConfig(**TINY), world=World(), trace=out)
    return np.load(out / "rank0.npz")


def test_two_processes_train_one_model_on_disjoint_shards(ddp):
    out, result = ddp
    assert sorted(p.name for p in out.iterdir() if p.suffix != ".npz") == [
        "ddp.json",
        "ddp.safetensors",
        "tiny.json",
    ]  # one checkpoint: rank 0's
    loaded = load_model(out / "ddp.safetensors")
    assert (loaded.training["processes"], loaded.training["global_batch"]) == (2, 2)
    assert loaded.training["steps_done"] == 2
    assert "rank 0/2 2 steps in" in result.stderr
    assert "rank 1/2" not in result.stderr  # rank 1 logs warnings only
    ranks = [np.load(out / f"rank{r}.npz") for r in range(2)]
    seen = [r["indices"].reshape(-1).tolist() for r in ranks]
    assert not set(seen[0]) & set(seen[1])
    assert sorted(seen[0] + seen[1]) == list(range(FRAMES))
    assert [r["shards"].tolist() for r in ranks] == [[0], [1]]
    np.testing.assert_allclose(ranks[0]["parameters"], ranks[1]["parameters"], 0, TOLERANCE)
    np.testing.assert_allclose(ranks[0]["gradient"], ranks[1]["gradient"], 0, TOLERANCE)
    torch.manual_seed(RUN["seed"])
    initial = torch.cat(
        [p.detach().reshape(-1) for p in build_model(ModelConfig(**TINY)).parameters()]
    )
    assert np.abs(ranks[0]["parameters"] - initial.numpy()).max() > 5e-4  # it trained


def test_two_processes_train_as_one_process_with_two_micro_batches(ddp, frames, tmp_path):
    """The same global batch split into the same shards: the mean gradient that DDP's
    all-reduce forms equals the one accumulated in one process, and so do the parameters."""
    out, _ = ddp
    ranks = [np.load(out / f"rank{r}.npz") for r in range(2)]
    one = _one_process(frames, tmp_path, micro_batches=2)
    np.testing.assert_array_equal(one["indices"][:, :, 0].T, [r["indices"][:, 0, 0] for r in ranks])
    assert one["shards"].tolist() == [0, 1]
    np.testing.assert_allclose(one["gradient"], ranks[0]["gradient"], 0, TOLERANCE)
    np.testing.assert_allclose(one["parameters"], ranks[0]["parameters"], 0, TOLERANCE)
    # One shard of both images is another run (its augmentation, BatchNorm statistics over
    # two images, its anchor sampling): the comparison above can fail.
    joined = _one_process(frames, tmp_path / "joined", batch_size=2)
    np.testing.assert_array_equal(joined["indices"][:, 0], one["indices"][:, :, 0])
    assert np.abs(joined["parameters"] - ranks[0]["parameters"]).max() > 1000 * TOLERANCE


def test_the_world_comes_from_torchruns_environment():
    assert World.from_environment({}) == World(0, 1, 0, launched=False)
    world = World.from_environment({"RANK": "3", "WORLD_SIZE": "4", "LOCAL_RANK": "1"})
    assert world == World(3, 4, 1, launched=True)
    assert not world.main
    assert world.backend() == ("nccl" if torch.cuda.is_available() else "gloo")
    assert World().device() == torch.device("cpu")  # a world of one trains on the CPU
    with pytest.raises(InvalidInputError, match=r"the environment has only \['RANK'\]"):
        World.from_environment({"RANK": "0"})
    with pytest.raises(InvalidInputError, match="are not integers"):
        World.from_environment({"RANK": "a", "WORLD_SIZE": "2", "LOCAL_RANK": "0"})
    with pytest.raises(InvalidInputError, match="0 ≤ rank < size"):
        World(2, 2)


def test_sampling_must_be_sharded_and_fit_the_data(frames, tmp_path):
    config = TrainConfig(**(RUN | {"sampling": "random"}))
    with pytest.raises(InvalidInputError, match="2 processes need sampling 'epochs'"):
        train([frames], tmp_path / "m", config, world=World(0, 2, 0, launched=True))
    config = TrainConfig(**(RUN | {"batch_size": 5}))
    with pytest.raises(InvalidInputError) as error:
        train([frames], tmp_path / "m", config, ModelConfig(**TINY), world=World())
    assert str(error.value) == (
        "a step needs 5 images per process (micro_batches 1 × batch_size 5), but 4 images "
        "over 1 process(es) give 4 each"
    )


def test_the_cli_trains_with_torchrun_when_asked_for_processes(tmp_path, monkeypatch):
    """`hrca vision train --nproc-per-node 2` runs the command the launch above ran, with
    the command's own options and the CPU cores shared between the processes."""
    calls = []
    monkeypatch.setattr(
        subprocess,
        "run",
        lambda command, check: calls.append(command) or subprocess.CompletedProcess(command, 0),
    )
    monkeypatch.setattr(os, "cpu_count", lambda: 16)
    options = ["--data", "a", "--data", "b", "--out", "m.safetensors", "--steps", "7"]
    result = CliRunner().invoke(app, ["vision", "train", *options, "--nproc-per-node", "2"])
    assert result.exit_code == 0, result.output
    assert calls == [
        torchrun_command(
            2,
            "hrca.vision.train",
            [
                *options[:-2],
                "--steps=7",
                "--seed=0",
                "--architecture",
                "mobilenet_v3_fpn",
                "--threads=8",
            ],
        )
    ]
    result = CliRunner().invoke(
        app, ["vision", "train", "--data", "a", "--architecture", "x", "--nproc-per-node", "2"]
    )
    assert result.exit_code == 1
    assert len(calls) == 1  # refused before torchrun
