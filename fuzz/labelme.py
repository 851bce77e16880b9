"""Fuzz the labelme reader (`hrca.vision.labelme.read_labelme`, then `read_image` and the
instance masks of what it read) with arbitrary files.

Documented error: FileFormatError. The image named by ``imagePath`` never exists beside the
scratch file, so `read_image` decodes the embedded ``imageData``.
"""

import contextlib
import sys

import atheris
from _harness import fuzz, scratch_file

with atheris.instrument_imports(include=["hrca"]):
    from hrca.errors import FileFormatError
    from hrca.vision.labelme import read_image, read_labelme

PATH = scratch_file(".json")
#: Largest image the target rasterises masks for [px] (a fuzzed 10⁹-px size only costs time).
MAX_PIXELS = 1 << 16


def one_input(data: bytes) -> None:
    PATH.write_bytes(data)
    try:
        annotation = read_labelme(PATH)
    except FileFormatError:
        return
    if annotation.width * annotation.height <= MAX_PIXELS:
        annotation.instances(tuple({shape.label for shape in annotation.shapes}))
    if annotation.image_path.startswith(("/", ".")) or "/" in annotation.image_path:
        return  # never open a file outside the scratch folder
    with contextlib.suppress(FileFormatError):
        read_image(PATH, annotation)


if __name__ == "__main__":
    fuzz("labelme", one_input)
    sys.exit(0)
