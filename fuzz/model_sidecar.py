"""Fuzz the model sidecar reader (`hrca.vision.model.read_model_sidecar`, the JSON beside the
safetensors weights) with arbitrary files.

Documented error: FileFormatError. What it accepts must build a detector, so the target checks
the config's fields without building one (a torch model per input is too slow to fuzz).
"""

import sys

import atheris
from _harness import fuzz, scratch_file

with atheris.instrument_imports(include=["hrca"]):
    from hrca.errors import FileFormatError
    from hrca.vision.model import ARCHITECTURES, read_model_sidecar

PATH = scratch_file(".json")
POSITIVE_INTS = (
    "min_size",
    "max_size",
    "fpn_channels",
    "box_representation",
    "mask_channels",
    "mask_layers",
    "box_samples",
    "detections_per_image",
)


def one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    try:
        config, training = read_model_sidecar(PATH)
    except FileFormatError:
        return
    problems = [
        f"{name} = {getattr(config, name)!r}"
        for name in POSITIVE_INTS
        if type(getattr(config, name)) is not int or getattr(config, name) <= 0
    ]
    if config.architecture not in ARCHITECTURES or not isinstance(training, dict):
        problems.append(f"architecture {config.architecture!r}, training {training!r}")
    if not all(s > 0 for level in config.anchor_sizes for s in level):
        problems.append(f"anchor_sizes {config.anchor_sizes}")
    if not all(a > 0 for a in config.aspect_ratios):
        problems.append(f"aspect_ratios {config.aspect_ratios}")
    if not (0.0 < config.box_nms <= 1.0 and 0.0 <= config.min_score <= 1.0):
        problems.append(f"box_nms {config.box_nms}, min_score {config.min_score}")
    if problems:
        raise AssertionError(f"the sidecar reader accepted {', '.join(problems)}")


if __name__ == "__main__":
    fuzz("model_sidecar", one_input)
    sys.exit(0)
