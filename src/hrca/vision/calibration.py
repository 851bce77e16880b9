"""Camera extrinsics from a ChArUco board (OpenCV aruco).

Two ways to T_base_camera, the camera's optical frame (x right, y down, z forward) in the
robot base frame:

- **board at a known pose** (`camera_from_board`): the board lies where its pose in the base
  frame is known (a fixture on the table, or touched up with the robot's tool), and one view
  gives T_base_camera = T_base_board · T_camera_board⁻¹;
- **board on the robot** (`hand_eye`): the board is fixed to the flange at an unknown pose,
  the robot shows it to the stationary camera from several poses, and both unknowns come
  from T_base_flange_i · T_flange_board = T_base_camera · T_camera_board_i (OpenCV's
  robot-world/hand-eye solver, with the camera in the role of OpenCV's "world" and the board
  in that of its "camera").

Board frame (OpenCV's ChArUco convention): origin at the board's outer top-left corner as
`CharucoBoard.image` draws it, x along its columns, y down its rows, z into the board; the
chessboard corners lie at multiples of the square length in the plane z = 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_angle, quat_from_matrix


@dataclass(frozen=True)
class CharucoBoard:
    """A ChArUco board: squares_x × squares_y chessboard squares of square_length [m], with
    ArUco markers of marker_length [m] from the predefined dictionary `dictionary` in the
    white squares. The default (270 × 180 mm) fits on A4 paper."""

    squares_x: int = 9
    squares_y: int = 6
    square_length: float = 0.030
    marker_length: float = 0.022
    dictionary: str = "DICT_4X4_50"

    def __post_init__(self) -> None:
        if self.squares_x < 2 or self.squares_y < 2:
            raise InvalidInputError(
                f"a ChArUco board needs ≥ 2 × 2 squares, got {self.squares_x} × {self.squares_y}"
            )
        if not 0.0 < self.marker_length < self.square_length:
            raise InvalidInputError(
                f"marker_length must be in (0, square_length = {self.square_length}) m, got "
                f"{self.marker_length}"
            )
        if not self.dictionary.startswith("DICT_") or not hasattr(cv2.aruco, self.dictionary):
            raise InvalidInputError(
                f"no ArUco dictionary {self.dictionary!r} (e.g. 'DICT_4X4_50', 'DICT_5X5_100')"
            )

    @property
    def size(self) -> tuple[float, float]:
        """Width and height of the board [m]."""
        return self.squares_x * self.square_length, self.squares_y * self.square_length

    def opencv(self) -> cv2.aruco.CharucoBoard:
        """The board as an OpenCV object."""
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(
            (self.squares_x, self.squares_y), self.square_length, self.marker_length, dictionary
        )

    def image(self, px_per_square: int = 100) -> NDArray:
        """The board as printed, (squares_y · px, squares_x · px) uint8 grey, no margin."""
        width, height = self.squares_x * px_per_square, self.squares_y * px_per_square
        return self.opencv().generateImage((width, height), marginSize=0, borderBits=1)


@dataclass(frozen=True)
class BoardObservation:
    """The board seen in one image.

    Attributes
    ----------
    T_camera_board : Pose
        Board frame in the camera's optical frame.
    n_corners : int
        Chessboard corners used.
    rms_reprojection : float
        Rms distance [px] between the corners found and those projected from the pose.
    """

    T_camera_board: Pose
    n_corners: int
    rms_reprojection: float


def _grey(image: object) -> NDArray:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
        got = image.dtype if isinstance(image, np.ndarray) else type(image).__name__
        raise InvalidInputError(f"the image must be a uint8 array, got {got}")
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    if image.ndim == 2:
        return image
    raise InvalidInputError(f"the image must be (H, W) grey or (H, W, 3) RGB, got {image.shape}")


def observe_board(
    image: NDArray,
    intrinsics: CameraIntrinsics,
    board: CharucoBoard | None = None,
    min_corners: int = 6,
) -> BoardObservation | None:
    """Find the board in an image and estimate its pose (solvePnP, iterative, on the
    chessboard corners, which OpenCV refines to sub-pixel accuracy from the markers).

    Parameters
    ----------
    image : (H, W, 3) RGB or (H, W) grey uint8 array
    intrinsics : CameraIntrinsics
        Of the image, distortion included.
    board : CharucoBoard, optional
        The board (default: 9 × 6 squares of 30 mm, 22 mm 4×4 markers).
    min_corners : int
        Fewer corners found (or all on one line): None.

    Returns
    -------
    BoardObservation, or None if the board is not seen well enough.

    Raises
    ------
    InvalidInputError
        If the image is not a uint8 grey or RGB array of the intrinsics' size.
    """
    grey = _grey(image)
    if grey.shape != (intrinsics.height, intrinsics.width):
        raise InvalidInputError(
            f"the image is {grey.shape[1]} × {grey.shape[0]} px, the intrinsics "
            f"{intrinsics.width} × {intrinsics.height}"
        )
    board = board or CharucoBoard()
    charuco = board.opencv()
    corners, ids, _, _ = cv2.aruco.CharucoDetector(charuco).detectBoard(grey)
    if ids is None or len(ids) < max(min_corners, 4):
        return None
    if charuco.checkCharucoCornersCollinear(ids):
        return None
    object_points, image_points = charuco.matchImagePoints(corners, ids)
    matrix = intrinsics.matrix()
    distortion = np.asarray(intrinsics.distortion, dtype=np.float64)
    ok, rvec, tvec = cv2.solvePnP(object_points, image_points, matrix, distortion)
    if not ok:
        return None
    projected, _ = cv2.projectPoints(object_points, rvec, tvec, matrix, distortion)
    offsets = projected.reshape(-1, 2) - image_points.reshape(-1, 2)
    rms = float(np.sqrt(np.mean(np.sum(offsets**2, axis=1))))
    rotation = cv2.Rodrigues(rvec)[0]
    return BoardObservation(Pose(tvec.ravel(), quat_from_matrix(rotation)), len(ids), rms)


def camera_from_board(observation: BoardObservation, T_base_board: Pose) -> Pose:
    """T_base_camera from one view of the board lying at the known pose T_base_board."""
    return T_base_board @ observation.T_camera_board.inverse()


@dataclass(frozen=True)
class HandEyeResult:
    """Extrinsics from views of a board on the flange.

    Attributes
    ----------
    T_base_camera : Pose
        Optical frame of the stationary camera in the base frame.
    T_flange_board : Pose
        Board frame on the flange.
    rms_position, rms_angle : float
        Rms disagreement [m], [rad] between T_base_flange_i · T_flange_board and
        T_base_camera · T_camera_board_i over the views.
    """

    T_base_camera: Pose
    T_flange_board: Pose
    rms_position: float
    rms_angle: float


def _split(poses: Sequence[Pose]) -> tuple[list[NDArray], list[NDArray]]:
    return [p.rotation_matrix for p in poses], [p.position.reshape(3, 1) for p in poses]


def hand_eye(T_base_flange: Sequence[Pose], T_camera_board: Sequence[Pose]) -> HandEyeResult:
    """T_base_camera and T_flange_board from N ≥ 3 robot poses and the board's pose seen at
    each (see the module docstring); the robot should turn the board about at least two
    different axes between views.

    Raises
    ------
    InvalidInputError
        With fewer than 3 pose pairs or lists of different lengths.
    """
    if len(T_base_flange) != len(T_camera_board) or len(T_base_flange) < 3:
        raise InvalidInputError(
            f"hand_eye needs ≥ 3 pairs of poses, got {len(T_base_flange)} robot poses and "
            f"{len(T_camera_board)} board poses"
        )
    # OpenCV solves T_cam_world · T_world_base = T_cam_gripper · T_gripper_base; with the
    # board as OpenCV's camera and our camera as its world: T_board_camera · T_camera_base =
    # T_board_flange · T_flange_base.
    R_a, t_a = _split([T.inverse() for T in T_camera_board])  # T_board_camera
    R_b, t_b = _split([T.inverse() for T in T_base_flange])  # T_flange_base
    R_cb, t_cb, R_bf, t_bf = cv2.calibrateRobotWorldHandEye(R_a, t_a, R_b, t_b)
    T_camera_base = Pose(t_cb.ravel(), quat_from_matrix(R_cb))
    T_board_flange = Pose(t_bf.ravel(), quat_from_matrix(R_bf))
    T_base_camera, T_flange_board = T_camera_base.inverse(), T_board_flange.inverse()
    lhs = [T @ T_flange_board for T in T_base_flange]
    rhs = [T_base_camera @ T for T in T_camera_board]
    positions = [np.linalg.norm(a.position - b.position) for a, b in zip(lhs, rhs, strict=True)]
    angles = [quat_angle(a.quaternion, b.quaternion) for a, b in zip(lhs, rhs, strict=True)]
    return HandEyeResult(
        T_base_camera,
        T_flange_board,
        float(np.sqrt(np.mean(np.square(positions)))),
        float(np.sqrt(np.mean(np.square(angles)))),
    )
