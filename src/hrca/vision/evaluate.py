"""How well a hole detector finds the labelled holes of labelme folders.

Per frame, detections scored ≥ the threshold are matched greedily, best score first, to the
unmatched labelled hole of highest mask IoU, when that IoU is ≥ 0.5. Then

- recall = matched holes / labelled holes, precision = matched / detections;
- mean IoU: the mean mask IoU of the matched pairs;
- centre error: distance [px] between the centroids of matched masks (median);
- mask AP: COCO's segmentation AP over IoU 0.50:0.95 and at 0.50 (pycocotools), from all
  detections the model returns (scores ≥ its ``min_score``);
- latency: wall time [ms] of `hrca.vision.model.detect` per frame, at the caller's torch
  thread count.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import torch
from numpy.typing import NDArray
from pycocotools import mask as coco_mask
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from hrca.errors import FileFormatError
from hrca.validation import float_in
from hrca.vision.dataset import HoleDataset
from hrca.vision.model import LoadedModel, detect, load_model

log = logging.getLogger(__name__)

#: progress(done, total) after each frame.
EvalProgress = Callable[[int, int], None]
MATCH_IOU = 0.5


@dataclass(frozen=True)
class Evaluation:
    """Scores of a detector on a set of frames (see the module docstring); NaN where a
    figure is undefined: precision without detections, IoU and centre error without a
    match."""

    frames: int
    holes: int
    detections: int
    matched: int
    recall: float
    precision: float
    mean_iou: float
    min_iou: float
    median_centre_error_px: float
    mask_ap: float
    mask_ap50: float
    latency_ms_median: float
    latency_ms_p90: float
    score_threshold: float

    def to_dict(self) -> dict[str, float | int]:
        """JSON-ready form."""
        return asdict(self)


def mask_iou(a: NDArray, b: NDArray) -> NDArray:
    """IoU (N, M) between masks a (N, H, W) and b (M, H, W) bool."""
    fa = a.reshape(len(a), -1).astype(np.float32)
    fb = b.reshape(len(b), -1).astype(np.float32)
    inter = fa @ fb.T
    union = fa.sum(1)[:, None] + fb.sum(1)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1.0), 0.0)


def match(truth: NDArray, predicted: NDArray) -> list[tuple[int, int, float]]:
    """Greedy matching of predicted masks (M, H, W), best first, to true masks (N, H, W):
    (true index, predicted index, IoU) for pairs with IoU ≥ 0.5."""
    if len(truth) == 0 or len(predicted) == 0:
        return []
    iou = mask_iou(predicted, truth)
    taken = np.zeros(len(truth), dtype=bool)
    pairs = []
    for p in range(len(predicted)):
        candidates = np.where(taken, -1.0, iou[p])
        t = int(np.argmax(candidates))
        if candidates[t] >= MATCH_IOU:
            taken[t] = True
            pairs.append((t, p, float(iou[p, t])))
    return pairs


def _centroid(mask: NDArray) -> NDArray:
    v, u = np.nonzero(mask)
    return np.array([u.mean(), v.mean()])


def evaluate(
    model: LoadedModel | str | os.PathLike,
    data: Sequence[str | os.PathLike],
    score_threshold: float = 0.5,
    progress: EvalProgress | None = None,
    threads: int | None = None,
) -> Evaluation:
    """Score a detector (or a checkpoint path) on labelme folders, with `threads` torch CPU
    threads (None: as set).

    Raises
    ------
    InvalidInputError
        If `score_threshold` is not a finite number in [0, 1].
    FileFormatError
        If a folder holds no labelme files, a file is broken, or the files label no hole
        at all (recall and mask AP need one).
    """
    score_threshold = float_in("score_threshold", score_threshold, 0.0, 1.0)
    if threads is not None:
        torch.set_num_threads(threads)
    loaded = model if isinstance(model, LoadedModel) else load_model(model)
    dataset = HoleDataset(data)
    images, annotations, results = [], [], []
    holes = detections = 0
    ious, errors, latencies = [], [], []
    for k in range(len(dataset)):
        image, truth, _ = dataset.read(k)
        start = time.perf_counter()
        found = detect(loaded.model, image, loaded.config.min_score)
        latencies.append(1000.0 * (time.perf_counter() - start))
        height, width = image.shape[:2]
        images.append({"id": k, "width": width, "height": height})
        for mask in truth:
            annotations.append(_coco_annotation(len(annotations) + 1, k, mask))
        for d in found:
            results.append({**_coco_annotation(0, k, d.mask), "score": d.score})
        kept = [d for d in found if d.score >= score_threshold]
        predicted = np.array([d.mask for d in kept]).reshape(len(kept), height, width)
        holes += len(truth)
        detections += len(kept)
        for t, p, iou in match(truth, predicted):
            ious.append(iou)
            errors.append(float(np.linalg.norm(_centroid(truth[t]) - _centroid(predicted[p]))))
        if progress is not None:
            progress(k + 1, len(dataset))
    if holes == 0:
        folders = ", ".join(str(folder) for folder in data)
        raise FileFormatError(
            f"the {len(dataset)} labelme frames of {folders} label no hole: recall and mask "
            "AP need at least one"
        )
    ap, ap50 = _coco_ap(images, annotations, results)
    matched = len(ious)
    return Evaluation(
        frames=len(dataset),
        holes=holes,
        detections=detections,
        matched=matched,
        recall=matched / holes,
        precision=matched / detections if detections else float("nan"),
        mean_iou=float(np.mean(ious)) if ious else float("nan"),
        min_iou=float(np.min(ious)) if ious else float("nan"),
        median_centre_error_px=float(np.median(errors)) if errors else float("nan"),
        mask_ap=ap,
        mask_ap50=ap50,
        latency_ms_median=float(np.median(latencies)),
        latency_ms_p90=float(np.percentile(latencies, 90)),
        score_threshold=float(score_threshold),
    )


def _coco_annotation(identifier: int, image: int, mask: NDArray) -> dict:
    rle = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
    rle["counts"] = rle["counts"].decode("ascii")
    return {
        "id": identifier,
        "image_id": image,
        "category_id": 1,
        "segmentation": rle,
        "area": float(coco_mask.area(rle)),
        "bbox": [float(x) for x in coco_mask.toBbox(rle)],
        "iscrowd": 0,
    }


def _coco_ap(images: list, annotations: list, results: list) -> tuple[float, float]:
    """COCO segmentation AP@[.5:.95] and AP@.5 (pycocotools prints; its output is kept
    out of stdout); `annotations` holds one at least."""
    if not results:
        return 0.0, 0.0
    with contextlib.redirect_stdout(io.StringIO()):
        truth = COCO()
        truth.dataset = {
            "images": images,
            "annotations": annotations,
            "categories": [{"id": 1, "name": "hole"}],
        }
        truth.createIndex()
        found = truth.loadRes(results)
        evaluation = COCOeval(truth, found, "segm")
        evaluation.evaluate()
        evaluation.accumulate()
        evaluation.summarize()
    return float(evaluation.stats[0]), float(evaluation.stats[1])
