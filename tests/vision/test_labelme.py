"""labelme files: round trip, rasterisation of polygons, circles and rectangles, instances
grouped by group_id, image checks and clear errors for broken files."""

import base64
import io
import json
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

from hrca.errors import FileFormatError, InvalidInputError
from hrca.vision.labelme import (
    Annotation,
    Shape,
    mask_polygon,
    read_image,
    read_labelme,
    write_labelme,
)


def ellipse(cx, cy, a, b, n=64):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack((cx + a * np.cos(t), cy + b * np.sin(t)))


def write_image(path, width=64, height=48):
    Image.fromarray(np.zeros((height, width, 3), dtype=np.uint8)).save(path)


@pytest.fixture
def annotation():
    return Annotation(
        "frame.png",
        64,
        48,
        (
            Shape("hole", ellipse(20.2, 15.7, 6.0, 4.5), "polygon", 0),
            Shape("hole", [[40.0, 20.0], [44.0, 20.0]], "circle", 1),
            Shape("hole", [[5.5, 30.5], [9.5, 35.5]], "rectangle", 2),
            Shape("bolt", [[50, 5], [60, 5], [55, 12]], "polygon", None),
        ),
    )


def test_round_trip_keeps_shapes_and_masks(tmp_path, annotation):
    write_labelme(tmp_path / "frame.json", annotation)
    back = read_labelme(tmp_path / "frame.json")
    assert (back.image_path, back.width, back.height) == ("frame.png", 64, 48)
    assert [s.shape_type for s in back.shapes] == [s.shape_type for s in annotation.shapes]
    assert [s.group_id for s in back.shapes] == [0, 1, 2, None]
    for a, b in zip(annotation.shapes, back.shapes, strict=True):
        np.testing.assert_array_equal(a.points, b.points)
        np.testing.assert_array_equal(a.mask(48, 64), b.mask(48, 64))
    document = json.loads((tmp_path / "frame.json").read_text())
    assert document["shapes"][0]["label"] == "hole"
    assert document["imageData"] is None


def test_masks_hold_the_pixels_whose_centres_are_inside():
    rectangle = Shape("hole", [[1.5, 2.5], [4.5, 3.5]], "rectangle").mask(6, 7)
    expected = np.zeros((6, 7), dtype=bool)
    expected[3, 2:5] = True
    np.testing.assert_array_equal(rectangle, expected)
    circle = Shape("hole", [[10.0, 10.0], [13.0, 10.0]], "circle").mask(20, 20)
    v, u = np.mgrid[0:20, 0:20]
    np.testing.assert_array_equal(circle, (u - 10) ** 2 + (v - 10) ** 2 <= 9)
    area = Shape("hole", ellipse(30.3, 20.6, 12.0, 7.0, 256)).mask(40, 60).sum()
    assert area == pytest.approx(np.pi * 12 * 7, rel=0.03)


def test_shapes_outside_the_image_give_empty_masks():
    assert not Shape("hole", ellipse(-20, -20, 5, 5)).mask(10, 10).any()


def test_instances_group_shapes_by_label_and_group_id(annotation):
    shapes = (
        Shape("hole", [[2, 2], [6, 2], [6, 6]], group_id=4),
        Shape("hole", [[10, 10], [14, 10], [14, 14]], group_id=4),
        Shape("hole", [[20, 2], [24, 2], [24, 6]]),
        Shape("hole", [[30, 2], [34, 2], [34, 6]]),
    )
    instances = Annotation("x.png", 40, 20, shapes).instances()
    assert [i.group_id for i in instances] == [4, None, None]
    assert instances[0].mask.sum() == shapes[0].mask(20, 40).sum() + shapes[1].mask(20, 40).sum()
    assert [i.label for i in annotation.instances()] == ["hole"] * 3
    assert len(annotation.instances(("bolt",))) == 1


def test_mask_polygon_rasterises_back_to_the_mask(rng):
    for _ in range(5):
        mask = Shape("hole", ellipse(*rng.uniform(15, 25, 2), *rng.uniform(3, 9, 2))).mask(40, 40)
        mask[int(rng.integers(15, 25)) :, :] = False  # cut, as an occluder does
        if mask.sum() < 4:
            continue
        polygon = mask_polygon(mask)
        np.testing.assert_array_equal(Shape("hole", polygon).mask(40, 40), mask)
    with pytest.raises(InvalidInputError, match="empty"):
        mask_polygon(np.zeros((5, 5), dtype=bool))


def test_read_image_checks_the_size(tmp_path, annotation):
    write_image(tmp_path / "frame.png")
    assert read_image(tmp_path / "frame.json", annotation).shape == (48, 64, 3)
    write_image(tmp_path / "frame.png", width=60)
    with pytest.raises(FileFormatError, match=r"64 × 48.*60 × 48"):
        read_image(tmp_path / "frame.json", annotation)


def test_read_image_uses_embedded_image_data(tmp_path):
    buffer = io.BytesIO()
    Image.fromarray(np.full((8, 10, 3), 7, dtype=np.uint8)).save(buffer, format="PNG")
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    annotation = Annotation("missing.png", 10, 8, (), data)
    write_labelme(tmp_path / "a.json", annotation)
    image = read_image(tmp_path / "a.json", read_labelme(tmp_path / "a.json"))
    assert image.shape == (8, 10, 3)
    assert image[0, 0, 0] == 7
    with pytest.raises(FileFormatError, match="does not exist"):
        read_image(tmp_path / "a.json", Annotation("missing.png", 10, 8))
    with pytest.raises(FileFormatError, match="cannot decode"):
        read_image(tmp_path / "a.json", Annotation("missing.png", 10, 8, (), "bm90IGFuIGltYWdl"))


def test_a_corrupt_image_is_a_clear_error(tmp_path, annotation):
    (tmp_path / "frame.png").write_bytes(b"not a png")
    with pytest.raises(FileFormatError, match="cannot decode"):
        read_image(tmp_path / "frame.json", annotation)


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ("{not json", "not a valid JSON"),
        ("[1, 2]", "JSON object"),
        ('{"shapes": []}', "no field 'imagePath'"),
        (
            '{"shapes": [], "imagePath": "a.png", "imageHeight": 0, "imageWidth": 4}',
            r"in \[1, 8192\]",
        ),
        (
            '{"shapes": [{"label": "hole", "points": [[0, 0], [1, 1]], "shape_type": "polygon"}],'
            ' "imagePath": "a.png", "imageHeight": 4, "imageWidth": 4}',
            r"shape 0 \('hole'\).*at least 3 points",
        ),
        (
            '{"shapes": [{"label": "hole", "points": [[0, 0]], "shape_type": "point"}],'
            ' "imagePath": "a.png", "imageHeight": 4, "imageWidth": 4}',
            "shape_type must be one of",
        ),
        (
            '{"shapes": [{"label": "hole"}], "imagePath": "a.png", "imageHeight": 4,'
            ' "imageWidth": 4}',
            "shape 0 has no field 'points'",
        ),
        (
            '{"shapes": [{"label": "hole", "points": [[0, 0], [1, 0], [1, 1]], "group_id": "a"}],'
            ' "imagePath": "a.png", "imageHeight": 4, "imageWidth": 4}',
            "group_id",
        ),
    ],
)
def test_broken_files_are_clear_errors_naming_the_file(tmp_path, document, message):
    path = tmp_path / "broken.json"
    path.write_text(document)
    with pytest.raises(FileFormatError, match=message) as error:
        read_labelme(path)
    assert "broken.json" in str(error.value)


def test_shapes_that_cover_no_pixel_are_left_out_with_a_warning(tmp_path, caplog):
    shapes = (
        Shape("hole", ellipse(20.2, 15.7, 6.0, 4.5), "polygon", 0),
        Shape("hole", [[700.0, 10.0], [720.0, 10.0], [710.0, 30.0]], "polygon", 1),
        Shape("hole", [[10.0, 10.0], [20.0, 10.0], [30.0, 10.0]], "polygon", 2),
        Shape("hole", [[5.1, 5.1], [5.9, 5.1], [5.5, 5.9]], "polygon", None),
        Shape("hole", [[-30.0, 20.0], [-20.0, 20.0]], "circle", None),
    )
    path = tmp_path / "frame.json"
    write_labelme(path, Annotation("frame.png", 64, 48, shapes))
    with caplog.at_level("WARNING", logger="hrca.vision.labelme"):
        annotation = read_labelme(path)
    assert [record.getMessage() for record in caplog.records] == [
        f"{path}: shape 1 ('hole') lies entirely outside the 64 × 48 px image: it is left out",
        f"{path}: shape 2 ('hole') has zero area: it is left out",
        f"{path}: shape 3 ('hole') covers no pixel centre: it is left out",
        f"{path}: shape 4 ('hole') lies entirely outside the 64 × 48 px image: it is left out",
    ]
    assert [instance.group_id for instance in annotation.instances()] == [0]


def test_a_broken_embedded_png_is_a_clear_error(tmp_path):
    # Found by fuzz/labelme.py: PIL raises SyntaxError on a corrupt chunk, which escaped.
    buffer = io.BytesIO()
    Image.fromarray(np.full((8, 10, 3), 7, dtype=np.uint8)).save(buffer, format="PNG")
    png = bytearray(buffer.getvalue())
    at = png.index(b"IDAT") - 4  # the chunk's length: 1 byte, so PIL reads garbage as a chunk
    png[at : at + 4] = struct.pack(">I", 1)
    annotation = Annotation("missing.png", 10, 8, (), base64.b64encode(png).decode("ascii"))
    write_labelme(tmp_path / "a.json", annotation)
    with pytest.raises(FileFormatError, match=r"a\.json: cannot decode the image"):
        read_image(tmp_path / "a.json", read_labelme(tmp_path / "a.json"))


def test_an_image_size_beyond_8k_is_refused_before_any_mask_is_made(tmp_path):
    # Found by fuzz/labelme.py: imageWidth 10^12 made numpy refuse the mask (ValueError).
    document = {
        "shapes": [{"label": "hole", "points": [[0, 0], [9, 0], [9, 9]]}],
        "imagePath": "a.png",
        "imageHeight": 4,
        "imageWidth": 10**12,
    }
    path = tmp_path / "huge.json"
    path.write_text(json.dumps(document))
    with pytest.raises(FileFormatError, match=r"imageWidth must be an integer in \[1, 8192\]"):
        read_labelme(path)


def test_the_image_size_is_checked_before_its_pixels_are_decoded(tmp_path, annotation):
    # A PNG whose header says 9000 × 9000 px: decoding its pixels would take 243 MB.
    buffer = io.BytesIO()
    Image.new("RGB", (64, 48)).save(buffer, format="PNG")
    png = bytearray(buffer.getvalue())
    png[16:24] = struct.pack(">II", 9000, 9000)
    png[29:33] = struct.pack(">I", zlib.crc32(png[12:29]))
    (tmp_path / "frame.png").write_bytes(png)
    with pytest.raises(FileFormatError, match=r"64 × 48.*9000 × 9000"):
        read_image(tmp_path / "frame.json", annotation)
