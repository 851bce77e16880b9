"""Synthetic frames from the twin (files, labels from the geometry, occlusion, seeds) and the
torch Dataset with its augmentation."""

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from hrca.devices import CameraIntrinsics
from hrca.errors import FileFormatError, InvalidInputError
from hrca.geometry import Pose
from hrca.vision.augmentation import Augment
from hrca.vision.dataset import HoleDataset, labelme_files, masks_to_boxes
from hrca.vision.hole_labels import hole_rim, label_hole
from hrca.vision.labelme import Annotation, Shape, read_labelme, write_labelme
from hrca.vision.synthesis import SynthConfig, frame_seed, paint_markings, render_frame, synthesize

K = CameraIntrinsics(640, 480, 615.0, 615.0, 319.5, 239.5)


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    out = tmp_path_factory.mktemp("synthetic")
    synthesize(3, 5, out, config=SynthConfig.nominal())
    return out


def test_synthesize_writes_the_documented_files(frames):
    assert [p.name for p in labelme_files(frames)] == ["00000.json", "00001.json", "00002.json"]
    index = json.loads((frames / "dataset.json").read_text())
    assert (index["format"], index["version"], index["n"]) == ("hrca.vision.synthetic", 1, 3)
    camera = json.loads((frames / "00000_camera.json").read_text())
    assert camera["format"] == "hrca.vision.camera"
    assert camera["intrinsics"]["fx"] == pytest.approx(615.0)
    assert camera["depth"]["unit"] == 0.001
    depth = np.asarray(Image.open(frames / "00000_depth.png"))
    assert depth.dtype == np.uint16
    assert depth.shape == (480, 640)
    seen = depth[depth > 0]
    assert 300 < np.median(seen) < 900  # mm: the table and the bar at ~0.3-0.8 m
    annotation = read_labelme(frames / "00000.json")
    assert annotation.image_path == "00000.png"
    assert np.asarray(Image.open(frames / "00000.png")).shape == (480, 640, 3)


def test_every_hole_is_labelled_at_the_projected_rim_in_nominal_scenes(frames):
    for k in range(3):
        annotation = read_labelme(frames / f"{k:05d}.json")
        camera = json.loads((frames / f"{k:05d}_camera.json").read_text())
        assert [s.group_id for s in annotation.shapes] == [0, 1, 2]
        assert all(s.label == "hole" for s in annotation.shapes)
        T_base_camera = Pose(
            camera["T_base_camera"]["position"], camera["T_base_camera"]["quaternion_wxyz"]
        )
        for shape, hole in zip(annotation.shapes, camera["scene"]["holes"], strict=True):
            assert hole["visible_fraction"] == pytest.approx(1.0)
            p = T_base_camera.inverse().transform(hole["position"])
            centre = (615.0 * p[0] / p[2] + 319.5, 615.0 * p[1] / p[2] + 239.5)
            mask = shape.mask(480, 640)
            v, u = np.nonzero(mask)
            assert np.hypot(u.mean() - centre[0], v.mean() - centre[1]) < 0.5
            assert 40 < mask.sum() < 250  # a Ø 8.5 mm opening at ~0.45 m, foreshortened


def test_frames_repeat_from_their_seed():
    a = render_frame(frame_seed(5, 1), SynthConfig())
    b = render_frame(frame_seed(5, 1), SynthConfig())
    np.testing.assert_array_equal(a.frame.color, b.frame.color)
    np.testing.assert_array_equal(a.frame.depth, b.frame.depth)
    assert frame_seed(5, 1) != frame_seed(5, 2) != frame_seed(6, 1)


def test_an_occluder_in_front_of_the_opening_removes_its_pixels():
    T_camera_hole = Pose([0.0, 0.0, 0.45], [0.0, 1.0, 0.0, 0.0])  # facing the camera
    rim = hole_rim(T_camera_hole, 0.00425, K)
    depth = np.full((480, 640), 0.46, dtype=np.float32)  # seen through the hole
    shape, fraction = label_hole(2, rim, depth, 0.5)
    assert fraction == pytest.approx(1.0, abs=0.05)
    np.testing.assert_allclose(shape.points, rim.polygon)
    depth[:240, :] = 0.40  # something 5 cm in front over the upper half
    shape, fraction = label_hole(2, rim, depth, 0.3)
    assert fraction == pytest.approx(0.5, abs=0.08)
    mask = shape.mask(480, 640)
    assert not mask[:240].any()
    assert mask[240:].sum() > 0
    assert label_hole(2, rim, depth, 0.6)[0] is None
    away = hole_rim(Pose([0.0, 0.0, 0.45]), 0.00425, K)  # the bar's underside
    assert label_hole(0, away, depth, 0.5) == (None, 0.0)


def test_markings_are_painted_on_the_table_only(rng):
    color = np.full((100, 120, 3), 128, dtype=np.uint8)
    table = np.zeros((100, 120), dtype=bool)
    table[:, :60] = True
    painted = paint_markings(color, table, rng, 30)
    np.testing.assert_array_equal(painted[:, 60:], color[:, 60:])
    assert (painted[:, :60] != 128).any()


def test_synthesize_refuses_bad_arguments(tmp_path):
    with pytest.raises(InvalidInputError, match="n must be"):
        synthesize(0, 1, tmp_path)
    with pytest.raises(InvalidInputError, match="seed must be"):
        synthesize(1, -1, tmp_path)
    with pytest.raises(InvalidInputError, match="gripper_fraction"):
        SynthConfig(gripper_fraction=2.0)


def test_dataset_items_are_torchvision_detection_samples(frames):
    dataset = HoleDataset([frames])
    image, target = dataset[0]
    assert image.shape == (3, 480, 640)
    assert 0.0 <= float(image.min()) <= float(image.max()) <= 1.0
    assert target["masks"].shape == (3, 480, 640)
    assert target["labels"].tolist() == [1, 1, 1]
    assert target["hole_index"].tolist() == [0, 1, 2]
    boxes, masks = target["boxes"].numpy(), target["masks"].numpy().astype(bool)
    for box, mask in zip(boxes, masks, strict=True):
        v, u = np.nonzero(mask)
        np.testing.assert_array_equal(box, [u.min(), v.min(), u.max() + 1, v.max() + 1])


def test_augmentation_moves_masks_with_the_image_and_repeats_from_its_seed(frames):
    first = HoleDataset([frames], Augment(crop=128), seed=3)
    second = HoleDataset([frames], Augment(crop=128), seed=3)
    for k in range(3):
        image, target = first[k]
        again, _ = second[k]
        assert image.shape == (3, 128, 128)
        np.testing.assert_array_equal(image.numpy(), again.numpy())
        for mask in target["masks"].numpy().astype(bool):
            # the hole stays dark against the bar around it
            ring = np.zeros_like(mask)
            v, u = np.nonzero(mask)
            ring[max(v.min() - 4, 0) : v.max() + 5, max(u.min() - 4, 0) : u.max() + 5] = True
            ring &= ~mask
            grey = image.numpy().mean(axis=0)
            assert grey[mask].mean() < grey[ring].mean()
    plain = Augment(crop=None, scale=(1.0, 1.0), flip=False, brightness=0, contrast=0)
    image = np.zeros((20, 30, 3), dtype=np.uint8)
    masks = np.zeros((1, 20, 30), dtype=bool)
    masks[0, 5:9, 2:6] = True
    _, out_masks = Augment(crop=None, scale=(1.0, 1.0), flip=True).apply(
        image, masks, np.random.default_rng(0)
    )
    assert out_masks.shape == (1, 20, 30)
    assert out_masks[0, 5:9, 2:6].all() or out_masks[0, 5:9, 24:28].all()
    assert plain.apply(image, masks, np.random.default_rng(0))[1].sum() == 16


def test_a_folder_of_real_labelme_images_reads_the_same_way(tmp_path):
    Image.fromarray(np.zeros((48, 64, 3), dtype=np.uint8)).save(tmp_path / "real.png")
    shape = Shape("hole", [[10, 10], [20, 10], [20, 18], [10, 18]], group_id=None)
    write_labelme(tmp_path / "real.json", Annotation("real.png", 64, 48, (shape,)))
    image, target = HoleDataset([tmp_path])[0]
    assert image.shape == (3, 48, 64)
    assert target["hole_index"].tolist() == [-1]
    assert target["masks"].sum() == shape.mask(48, 64).sum()
    with pytest.raises(FileFormatError, match="is not a folder"):
        HoleDataset([tmp_path / "missing"])


def test_empty_folders_are_refused(tmp_path):
    with pytest.raises(FileFormatError, match="holds no labelme"):
        labelme_files(tmp_path)
    assert masks_to_boxes(np.zeros((0, 4, 4), dtype=bool)).shape == (0, 4)


TRAINING_IMPORTS = """
import sys

import hrca.vision.augmentation
import hrca.vision.dataset
import hrca.vision.train

print(sorted(m for m in sys.modules if m.split(".")[0] == "mujoco" or m.startswith("hrca.sim")))
"""


def test_training_on_labelme_folders_needs_no_twin():
    """The Dataset, the augmentation and the training loop import neither MuJoCo nor
    hrca.sim (in a fresh interpreter: this one has imported both)."""
    result = subprocess.run(
        [sys.executable, "-c", TRAINING_IMPORTS], capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "[]"
