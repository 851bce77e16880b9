"""The learned detector's fast path: the region above the table (from depth), the crop's
masks mapped back into the frame, fewer proposals; it finds the holes today's path finds."""

import numpy as np
import pytest
import torch

from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError
from hrca.geometry import Pose
from hrca.vision.evaluate import match
from hrca.vision.model import (
    ModelConfig,
    build_model,
    check_region,
    detect,
    fuse_batch_norms,
    limit_proposals,
    paste_masks,
)
from hrca.vision.pipeline import FAST_PROPOSALS, make_detector
from hrca.vision.roi import ALIGN, RegionSettings, grow_region, region_around, region_from_depth
from hrca.vision.synthesis import SynthConfig, frame_seed, render_frame

#: Fresh scenes (the shipped model was trained on seeds 1 and 2).
SEED = 7_100_017
MM = 1e-3


@pytest.fixture(scope="module")
def samples():
    return [render_frame(frame_seed(SEED, k), SynthConfig.nominal()) for k in range(3)]


@pytest.fixture(scope="module")
def detectors():
    return make_detector("learned", fast=False), make_detector("learned")


def test_masks_of_a_crop_map_back_into_the_frame_exactly():
    torch.manual_seed(3)
    probabilities = torch.rand((2, 14, 14))
    boxes_crop = torch.tensor([[10.3, 7.6, 22.9, 19.2], [40.0, 30.5, 52.25, 41.0]])
    u0, v0, height, width = 96, 64, 480, 640
    crop = paste_masks(probabilities, boxes_crop, 96, 128)  # the masks in the crop's pixels
    placed = torch.zeros((2, height, width))
    placed[:, v0 : v0 + 96, u0 : u0 + 128] = crop
    shifted = boxes_crop + torch.tensor([u0, v0, u0, v0], dtype=torch.float32)
    direct = paste_masks(probabilities, shifted, height, width)  # what detect does
    np.testing.assert_allclose(direct.numpy(), placed.numpy(), atol=1e-5)
    assert np.count_nonzero(direct.numpy() > 0.5) > 50


def test_regions_are_checked():
    assert check_region((0, 0, 640, 480), 480, 640) == (0, 0, 640, 480)
    assert check_region(np.array([1, 2, 3, 4]), 480, 640) == (1, 2, 3, 4)
    for bad in [(0, 0, 641, 480), (5, 0, 5, 10), (0.5, 0, 10, 10), (0, 0, 10), None]:
        with pytest.raises(InvalidInputError, match="region must be 4 integers"):
            check_region(bad, 480, 640)


def test_regions_grow_to_multiples_of_32_inside_the_frame():
    u0, v0, u1, v1 = grow_region((100, 200, 150, 230), 10, 480, 640)
    assert (u1 - u0) % ALIGN == 0
    assert (v1 - v0) % ALIGN == 0
    assert u0 <= 90
    assert v0 <= 190
    assert u1 >= 160
    assert v1 >= 240
    assert grow_region((-50, -50, 700, 500), 8, 480, 640) == (0, 0, 640, 480)
    assert grow_region((620, 470, 640, 480), 8, 480, 640)[2:] == (640, 480)
    u0, v0, u1, v1 = region_around([[300.2, 200.7], [360.9, 215.1]], 16, 480, 640)
    assert u0 <= 284
    assert v0 <= 184
    assert u1 >= 377
    assert v1 >= 232
    with pytest.raises(InvalidInputError):
        region_around(np.zeros((0, 2)), 16, 480, 640)


def test_the_region_above_the_table_holds_every_hole(samples):
    for sample in samples:
        frame = sample.frame
        region = region_from_depth(frame.depth, frame.intrinsics, frame.T_base_camera)
        u0, v0, u1, v1 = region
        assert (u1 - u0) * (v1 - v0) < 0.5 * 640 * 480
        T_camera_base = frame.T_base_camera.inverse()
        for T_base_hole in sample.scene.hole_poses():
            u, v = frame.intrinsics.project((T_camera_base @ T_base_hole).position)
            assert u0 + 16 <= u < u1 - 16
            assert v0 + 16 <= v < v1 - 16


def test_a_bare_table_has_no_region():
    k = CameraIntrinsics(640, 480, 600.0, 600.0, 319.5, 239.5)
    T_base_camera = Pose([0.0, 0.0, 0.8], [0.0, 1.0, 0.0, 0.0])  # looking straight down
    depth = np.full((480, 640), 0.8)
    assert region_from_depth(depth, k, T_base_camera) is None
    depth[200:240, 300:360] = 0.7  # a box 10 cm tall
    u0, v0, u1, v1 = region_from_depth(depth, k, T_base_camera, RegionSettings(margin_px=8))
    assert u0 <= 300
    assert v0 <= 200
    assert u1 >= 360
    assert v1 >= 240
    assert u1 - u0 <= 128
    assert v1 - v0 <= 96


def test_proposal_limits_are_set_and_checked(detectors):
    _, fast = detectors
    assert fast.model.rpn.post_nms_top_n() == FAST_PROPOSALS["post_nms"]
    assert fast.model.roi_heads.detections_per_img == FAST_PROPOSALS["detections"]
    with pytest.raises(InvalidInputError, match="post_nms"):
        limit_proposals(fast.model, post_nms=0)


def test_the_fast_path_finds_the_holes_todays_path_finds(samples, detectors):
    today, fast = detectors
    for sample in samples:
        frame = sample.frame
        region = fast.region_of(frame)
        assert region is not None
        full = detect(today.model, frame.color, 0.5)
        cropped = detect(fast.model, frame.color, 0.5, region)
        truth = np.array([i.mask for i in sample.annotation.instances()])
        on_holes = [[p for _, p, _ in match(truth, np.array([d.mask for d in found]))]
                    for found in (full, cropped)]  # fmt: skip
        assert len(on_holes[0]) == len(on_holes[1]) == len(truth) == 3  # the same recall
        assert len(cropped) <= len(full)  # the full frame's extra ones are on the table
        centroid = [np.argwhere(full[p].mask).mean(axis=0) for p in on_holes[0]]
        for p in on_holes[1]:  # each fast mask has a full-frame mask at the same place
            at = np.argwhere(cropped[p].mask).mean(axis=0)
            assert min(np.linalg.norm(at - c) for c in centroid) < 0.5  # px
        slow, quick = today(frame).by_index(), fast(frame).by_index()
        assert sorted(quick) == sorted(slow) == [0, 1, 2]
        for index, hole in quick.items():
            assert hole.T_base_hole.distance(slow[index].T_base_hole)[0] < 0.3 * MM
            truth = sample.scene.hole_poses()[index]
            assert hole.T_base_hole.distance(truth)[0] < 1 * MM


def test_folding_the_batch_norms_keeps_the_function():
    torch.manual_seed(1)
    model = build_model(ModelConfig()).eval()
    for module in model.modules():  # statistics that are not the identity
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.2, 0.2)
            module.running_var.uniform_(0.5, 2.0)
    x = torch.rand((1, 3, 64, 96))
    with torch.inference_mode():
        before = model.backbone(x)
        assert fuse_batch_norms(model) > 40
        after = model.backbone(x)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in model.backbone.modules())
    for key, value in before.items():
        np.testing.assert_allclose(after[key].numpy(), value.numpy(), rtol=1e-4, atol=1e-4)


def test_without_extrinsics_the_fast_path_sees_the_whole_frame(samples, detectors):
    from dataclasses import replace

    _, fast = detectors
    frame = replace(samples[0].frame, T_base_camera=None)
    assert fast.region_of(frame) is None
    assert fast.region_of(samples[0].frame) is not None
