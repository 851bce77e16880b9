"""The hole detector: builders, checkpoints (safetensors + JSON sidecar), local initial
weights, inference, a few training steps, the evaluation's matching, and the shipped model
on scenes it has never seen."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from hrca.errors import FileFormatError, InvalidInputError
from hrca.vision.augmentation import Augment
from hrca.vision.evaluate import evaluate, mask_iou, match
from hrca.vision.model import (
    SHIPPED_MODEL,
    ModelConfig,
    build_model,
    detect,
    load_init,
    load_model,
    parameter_count,
    paste_masks,
    read_model_sidecar,
    save_model,
    shipped_model,
    write_model_sidecar,
)
from hrca.vision.synthesis import SynthConfig, synthesize
from hrca.vision.train import TrainConfig, train

#: Far from the training seeds (1 and 2) of the shipped model.
HELD_OUT_SEED = 7_000_001


@pytest.fixture(scope="module")
def light():
    torch.manual_seed(0)
    return build_model(ModelConfig()).eval()


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    out = tmp_path_factory.mktemp("frames")
    synthesize(2, 11, out)
    return out


def test_builders_make_two_class_mask_rcnns():
    config = ModelConfig()
    model = build_model(config)
    assert model.roi_heads.box_predictor.cls_score.out_features == 2
    assert model.roi_heads.mask_predictor.mask_fcn_logits.out_channels == 2
    assert model.backbone.out_channels == 128
    assert 4e6 < parameter_count(model) < 8e6
    r50 = build_model(ModelConfig.resnet50())
    assert r50.backbone.out_channels == 256
    assert parameter_count(r50) > 40e6
    lite0 = build_model(ModelConfig(architecture="efficientnet_lite0_fpn"))
    features = lite0.backbone.body(torch.zeros((1, 3, 64, 96)))
    assert [tuple(f.shape[1:]) for f in features.values()] == [
        (40, 8, 12),
        (112, 4, 6),
        (320, 2, 3),
    ]
    with pytest.raises(InvalidInputError, match="architecture must be one of"):
        ModelConfig(architecture="yolo")
    with pytest.raises(InvalidInputError, match="needs 4 levels"):
        ModelConfig(anchor_sizes=((16,), (32,)))


def test_detect_returns_masks_scores_and_boxes(light):
    image = np.zeros((120, 160, 3), dtype=np.uint8)
    found = detect(light, image, score_threshold=0.0)
    assert isinstance(found, list)
    for d in found:
        assert d.mask.shape == (120, 160)
        assert d.mask.dtype == bool
        assert d.box.shape == (4,)
        assert 0.0 <= d.score <= 1.0
    with pytest.raises(InvalidInputError, match="uint8 RGB"):
        detect(light, np.zeros((10, 10)), 0.5)


def test_masks_are_pasted_with_sub_pixel_boxes():
    full = torch.ones((1, 28, 28))
    pasted = paste_masks(full, torch.tensor([[10.0, 20.0, 22.0, 29.0]]), 40, 50)[0] > 0.5
    v, u = np.nonzero(pasted.numpy())
    assert (u.min(), u.max(), v.min(), v.max()) == (10, 22, 20, 29)  # centres in the box
    shifted = paste_masks(full, torch.tensor([[10.4, 20.0, 22.4, 29.0]]), 40, 50)[0] > 0.5
    v, u = np.nonzero(shifted.numpy())
    assert (u.min(), u.max()) == (11, 22)
    left = torch.zeros((1, 28, 28))
    left[:, :, :14] = 1.0  # the left half of the box
    half = paste_masks(left, torch.tensor([[10.0, 20.0, 24.0, 29.0]]), 40, 50)[0] > 0.5
    assert np.nonzero(half.numpy())[1].max() == 16  # centres up to x0 + 7 px
    assert paste_masks(full, torch.tensor([[60.0, 60.0, 70.0, 70.0]]), 40, 50).sum() == 0


def test_checkpoints_round_trip(tmp_path, light):
    image = np.random.default_rng(0).integers(0, 255, (96, 128, 3), dtype=np.uint8)
    path = save_model(tmp_path / "m", light, ModelConfig(), {"steps": 3})
    assert path.name == "m.safetensors"
    sidecar = json.loads((tmp_path / "m.json").read_text())
    assert (sidecar["format"], sidecar["version"]) == ("hrca.vision.model", 1)
    assert sidecar["config"]["architecture"] == "mobilenet_v3_fpn"
    loaded = load_model(path)
    assert loaded.training == {"steps": 3}
    for name, tensor in light.state_dict().items():
        torch.testing.assert_close(loaded.model.state_dict()[name], tensor)
    half = load_model(save_model(tmp_path / "h", light, ModelConfig(), half=True))
    assert half.model.state_dict()["backbone.fpn.layer_blocks.0.0.weight"].dtype == torch.float32
    with torch.inference_mode():
        a = light.backbone(torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255)
        b = half.model.backbone(torch.from_numpy(image).permute(2, 0, 1)[None].float() / 255)
    torch.testing.assert_close(a["0"], b["0"], atol=2e-2, rtol=2e-2)


def test_broken_checkpoints_are_clear_errors(tmp_path, light):
    path = save_model(tmp_path / "m", light, ModelConfig())
    with pytest.raises(FileNotFoundError, match=r"^no model weights file .*/none\.safetensors$"):
        load_model(tmp_path / "none.safetensors")
    (tmp_path / "lone.safetensors").write_bytes(path.read_bytes())
    with pytest.raises(FileNotFoundError, match=r"lone\.safetensors has no sidecar lone\.json"):
        load_model(tmp_path / "lone.safetensors")
    save_file({"x": torch.zeros(2)}, str(path))
    with pytest.raises(FileFormatError, match="does not fit"):
        load_model(path)
    path.write_bytes(b"garbage")
    with pytest.raises(FileFormatError, match="not a safetensors file"):
        load_model(path)
    (tmp_path / "m.json").write_text(json.dumps({"format": "other", "version": 1}))
    with pytest.raises(FileFormatError, match="format 'other'"):
        load_model(path)


def test_a_checkpoint_is_never_written_over_a_directory(tmp_path, light):
    (tmp_path / "m.safetensors").mkdir()
    with pytest.raises(InvalidInputError, match=r"m\.safetensors is a directory, not a file"):
        save_model(tmp_path / "m", light, ModelConfig())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.safetensors"]
    assert not list((tmp_path / "m.safetensors").iterdir())


def test_local_initial_weights_copy_what_fits(tmp_path, light):
    state = {k: v + 1.0 for k, v in light.state_dict().items() if k.startswith("backbone.body")}
    state["roi_heads.box_predictor.cls_score.weight"] = torch.zeros(91, 256)  # COCO's 91 classes
    torch.save(state, tmp_path / "init.pth")
    model = build_model(ModelConfig())
    copied = load_init(model, tmp_path / "init.pth")
    assert copied == len(state) - 1
    name = "backbone.body.0.0.weight"
    torch.testing.assert_close(model.state_dict()[name], light.state_dict()[name] + 1.0)
    lite0 = build_model(ModelConfig(architecture="efficientnet_lite0_fpn"))
    imagenet = {k[len("backbone.body.") :]: v for k, v in lite0.state_dict().items() if "body" in k}
    save_file(imagenet, str(tmp_path / "lite0.safetensors"))  # names as the ImageNet weights
    assert load_init(lite0, tmp_path / "lite0.safetensors", prefix="backbone.body.") == len(
        imagenet
    )
    save_file({"unrelated": torch.zeros(3)}, str(tmp_path / "bad.safetensors"))
    with pytest.raises(FileFormatError, match="no tensor"):
        load_init(model, tmp_path / "bad.safetensors")


def test_a_few_training_steps_write_a_checkpoint_that_evaluates(tmp_path, frames):
    config = TrainConfig(
        steps=2, batch_size=1, warmup=1, checkpoint_every=1, augment=Augment(crop=96), threads=1
    )
    seen = []
    result = train(
        [frames], tmp_path / "tiny", config, progress=lambda s, n, losses: seen.append(s)
    )
    assert seen == [1, 2]
    assert result.steps == 2
    assert all(np.isfinite(v) for v in result.final_losses.values())
    loaded = load_model(result.path)
    assert loaded.training["steps_done"] == 2
    scores = evaluate(loaded, [frames], score_threshold=0.5)
    assert scores.frames == 2
    assert scores.holes >= 1
    assert 0.0 <= scores.recall <= 1.0


@pytest.mark.parametrize("score", [-1.0, float("nan"), 5.0, float("inf")])
def test_a_score_threshold_outside_0_to_1_is_refused(score, frames):
    with pytest.raises(InvalidInputError) as error:  # before the model is loaded
        evaluate(SHIPPED_MODEL, [frames], score_threshold=score)
    assert str(error.value) == f"score_threshold must be a finite number in [0, 1], got {score!r}"


def test_frames_without_a_labelled_hole_are_a_clear_error(tmp_path, frames):
    document = json.loads((frames / "00000.json").read_text())
    (tmp_path / document["imagePath"]).write_bytes((frames / document["imagePath"]).read_bytes())
    (tmp_path / "00000.json").write_text(json.dumps(document | {"shapes": []}))
    with pytest.raises(FileFormatError) as error:
        evaluate(shipped_model(), [tmp_path], score_threshold=0.5)
    assert str(error.value) == (
        f"the 1 labelme frames of {tmp_path} label no hole: recall and mask AP need at least one"
    )


def test_matching_pairs_best_scores_first():
    truth = np.zeros((2, 10, 10), dtype=bool)
    truth[0, 1:4, 1:4] = True
    truth[1, 6:9, 6:9] = True
    predicted = np.zeros((3, 10, 10), dtype=bool)
    predicted[0, 6:9, 6:9] = True  # exact on hole 1
    predicted[1, 1:4, 1:3] = True  # 6/9 of hole 0
    predicted[2, 1:4, 1:4] = True  # a duplicate of hole 0 after the first
    np.testing.assert_allclose(mask_iou(predicted[:2], truth), [[0, 1], [6 / 9, 0]])
    assert match(truth, predicted) == [(1, 0, 1.0), (0, 1, pytest.approx(6 / 9))]
    assert match(truth, predicted[:0]) == []


def test_the_shipped_model_finds_every_hole_in_unseen_scenes(tmp_path):
    """Recall ≥ 0.99 and mean mask IoU ≥ 0.85 on 12 fresh frames of the task's placement
    range (all holes in view), seeds far from the training seeds."""
    assert SHIPPED_MODEL.is_file(), "the shipped model is missing (scripts/make_vision_model.py)"
    assert SHIPPED_MODEL.stat().st_size <= 25 * 2**20
    synthesize(12, HELD_OUT_SEED, tmp_path, config=SynthConfig.nominal())
    scores = evaluate(shipped_model(), [tmp_path], score_threshold=0.5)
    assert scores.holes == 36
    assert scores.recall >= 0.99
    assert scores.mean_iou >= 0.85


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"box_nms": 5.3}, r"box_nms must be a finite number in \(0, 1\], got 5\.3"),
        ({"min_score": -0.5}, r"min_score must be a finite number in \[0, 1\]"),
        ({"min_size": "480"}, r"min_size must be an integer > 0, got '480'"),
        ({"mask_layers": 0}, r"mask_layers must be an integer > 0, got 0"),
        ({"anchor_sizes": [["a"], [1], [2], [3]]}, r"anchor_sizes must be an integer > 0"),
        ({"anchor_sizes": 12}, r"needs 4 levels of anchor sizes"),
        ({"aspect_ratios": []}, r"one aspect ratio or more"),
        ({"aspect_ratios": [-1.0]}, r"aspect_ratios must be a finite number > 0"),
        ({"colour": 1}, r"unexpected keyword argument 'colour'"),
    ],
)
def test_a_sidecar_with_a_bad_config_field_is_refused_naming_it(tmp_path, change, message):
    # Found by fuzz/model_sidecar.py: box_nms 5.3 was accepted, min_size "480" reached torch.
    sidecar = write_model_sidecar(tmp_path / "m.safetensors", ModelConfig())
    document = json.loads(sidecar.read_text())
    document["config"].update(change)
    sidecar.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=rf"m\.json: bad model config: .*{message}"):
        read_model_sidecar(sidecar)


def test_a_sidecar_round_trips_and_its_training_record_must_be_an_object(tmp_path):
    config = ModelConfig.resnet50()
    sidecar = write_model_sidecar(tmp_path / "r.safetensors", config, {"epochs": 2})
    assert sidecar.name == "r.json"
    assert read_model_sidecar(sidecar) == (config, {"epochs": 2})
    document = json.loads(sidecar.read_text()) | {"training": [1, 2]}
    sidecar.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=r"r\.json: training must be a JSON object, got list"):
        read_model_sidecar(sidecar)
