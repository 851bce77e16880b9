"""The camera's extrinsics from a folder of ChArUco images (`hrca.vision.calibration`), as the
camera's entry of the cell's calibration (``hrca calibrate camera --images DIR``).

The folder holds the images (PNG or JPEG) and ``views.json``::

    {"intrinsics": {"width": 1280, "height": 720, "fx": 910.0, "fy": 910.0,
                    "cx": 640.0, "cy": 360.0, "distortion": [0, 0, 0, 0, 0]},
     "board": {"squares_x": 9, "squares_y": 6, "square_length_m": 0.03,
               "marker_length_m": 0.022, "dictionary": "DICT_4X4_50"},
     "T_base_board": {"position": [0.5, 0.0, 0.0], "quaternion_wxyz": [1, 0, 0, 0]},
     "views": [{"image": "view_0.png"}, ...]}

``board`` is optional (the default board); with ``T_base_board`` (the board at a known pose)
each view gives T_base_camera (`camera_from_board`) and their mean is kept; without it each
view needs ``T_base_flange`` (the robot's pose the board is fixed to, base frame) and the
views are solved together (`hand_eye`, ≥ 3 views turned about two axes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from hrca.cell.calibration import CameraCalibration, CellFileStamp, utc_now
from hrca.devices import CameraIntrinsics
from hrca.errors import FileFormatError, HrcaError, InvalidInputError
from hrca.geometry import Pose, quat_angle, quat_normalize
from hrca.jsonfile import load_document, read_json_object
from hrca.validation import finite_array, unit_quaternions
from hrca.vision.calibration import CharucoBoard, camera_from_board, hand_eye, observe_board

#: The file of a calibration folder that describes its views.
VIEWS_FILE = "views.json"


def _pose(where: str, value: Any) -> Pose:
    if not isinstance(value, dict):
        raise InvalidInputError(f"{where} must be an object with position and quaternion_wxyz")
    position = finite_array(f"{where}.position", value["position"], (3,))
    return Pose(position, unit_quaternions(f"{where}.quaternion_wxyz", value["quaternion_wxyz"]))


def _intrinsics(value: dict[str, Any]) -> CameraIntrinsics:
    distortion = finite_array("intrinsics.distortion", value.get("distortion", [0.0] * 5), (5,))
    sizes = [value["width"], value["height"]]
    if any(isinstance(v, bool) or not isinstance(v, int) or v <= 0 for v in sizes):
        raise InvalidInputError(f"intrinsics.width and height must be integers > 0, got {sizes}")
    focal = finite_array("intrinsics.fx, fy, cx, cy", [value[k] for k in ("fx", "fy", "cx", "cy")])
    if focal[0] <= 0 or focal[1] <= 0:
        raise InvalidInputError(f"intrinsics.fx and fy must be > 0 [px], got {focal[:2].tolist()}")
    return CameraIntrinsics(*sizes, *(float(v) for v in focal), tuple(float(d) for d in distortion))


def _board(value: dict[str, Any] | None) -> CharucoBoard:
    if value is None:
        return CharucoBoard()
    return CharucoBoard(
        int(value["squares_x"]),
        int(value["squares_y"]),
        float(value["square_length_m"]),
        float(value["marker_length_m"]),
        str(value.get("dictionary", "DICT_4X4_50")),
    )


def mean_pose(poses: list[Pose]) -> Pose:
    """The mean of poses: mean position, and the quaternion of largest eigenvalue of
    Σ q qᵀ (sign-free, Markley's average)."""
    quaternions = np.array([p.quaternion for p in poses])
    _, vectors = np.linalg.eigh(quaternions.T @ quaternions)
    q = vectors[:, -1]
    return Pose(
        np.mean([p.position for p in poses], axis=0), quat_normalize(q * np.sign(q[0] or 1))
    )


def camera_from_images(
    folder: str | Path, cell_file: str | Path | None = None
) -> CameraCalibration:
    """T_base_camera from the ChArUco views of `folder` (its ``views.json``, see the module),
    as the camera's entry (method ``"charuco"``, dated now): each view's image name, board
    pose in the camera, corners and rms reprojection [px], and T_base_board or T_base_flange
    (whichever the folder gave); and the
    residuals: ``rms_reprojection_px`` over the views, ``rms_position_m`` and
    ``rms_angle_rad`` of the views' disagreement.

    Raises
    ------
    FileFormatError
        If views.json is missing or bad, or an image cannot be read.
    HrcaError
        If the board is not seen in a view, or too few views for the hand-eye solve.
    """
    folder = Path(folder)
    path = folder / VIEWS_FILE
    if not path.exists():
        raise FileFormatError(f"no {VIEWS_FILE} in {folder} (docs/real-cell.md says what it holds)")
    document = read_json_object(path)

    def parse(document: dict[str, Any]) -> tuple[Any, ...]:
        views = document["views"]
        if not isinstance(views, list) or not views:
            raise InvalidInputError(f"views must be a non-empty list, got {views!r}")
        known = document.get("T_base_board")
        board_pose = None if known is None else _pose("T_base_board", known)
        flanges = []
        for k, view in enumerate(views):
            if not isinstance(view.get("image"), str):
                raise InvalidInputError(f"views[{k}].image must be a file name")
            if board_pose is None:
                flanges.append(_pose(f"views[{k}].T_base_flange", view["T_base_flange"]))
        return (
            _intrinsics(document["intrinsics"]),
            _board(document.get("board")),
            board_pose,
            views,
            flanges,
        )

    intrinsics, board, T_base_board, views, flanges = load_document(parse, document, path)
    seen, records = [], []
    for k, view in enumerate(views):
        image_path = folder / view["image"]
        image = cv2.imread(str(image_path), cv2.IMREAD_COLOR)
        if image is None:
            raise FileFormatError(f"cannot read the image {image_path} (views[{k}])")
        observation = observe_board(cv2.cvtColor(image, cv2.COLOR_BGR2RGB), intrinsics, board)
        if observation is None:
            raise HrcaError(f"the ChArUco board is not seen well enough in {image_path}")
        seen.append(observation)
        record = {
            "image": view["image"],
            "T_camera_board": observation.T_camera_board.to_dict(),
            "corners": observation.n_corners,
            "rms_reprojection_px": observation.rms_reprojection,
        }
        if flanges:
            record["T_base_flange"] = flanges[k].to_dict()
        else:
            record["T_base_board"] = T_base_board.to_dict()
        records.append(record)
    reprojection = float(np.sqrt(np.mean([o.rms_reprojection**2 for o in seen])))
    if T_base_board is not None:
        each = [camera_from_board(o, T_base_board) for o in seen]
        T_base_camera = mean_pose(each)
        offsets = [np.linalg.norm(p.position - T_base_camera.position) for p in each]
        angles = [quat_angle(p.quaternion, T_base_camera.quaternion) for p in each]
        rms_position = float(np.sqrt(np.mean(np.square(offsets))))
        rms_angle = float(np.sqrt(np.mean(np.square(angles))))
    else:
        try:
            result = hand_eye(flanges, [o.T_camera_board for o in seen])
        except InvalidInputError as error:
            raise HrcaError(f"{path}: {error}") from error
        T_base_camera, rms_position, rms_angle = (
            result.T_base_camera,
            result.rms_position,
            result.rms_angle,
        )
    return CameraCalibration(
        utc_now(),
        T_base_camera,
        "charuco",
        tuple(records),
        {
            "rms_reprojection_px": reprojection,
            "rms_position_m": rms_position,
            "rms_angle_rad": rms_angle,
        },
        None if cell_file is None else CellFileStamp.of(cell_file),
    )
