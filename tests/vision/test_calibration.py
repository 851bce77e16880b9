"""Camera extrinsics from a ChArUco board: rendered in the twin at a known pose (error against
the model's camera), hand–eye on synthetic robot poses, and what is refused."""

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from hrca.devices import CameraIntrinsics
from hrca.errors import InvalidInputError
from hrca.geometry import Pose, quat_angle, quat_exp
from hrca.sim.camera import SimRGBDCamera
from hrca.sim.cell import SimCell
from hrca.sim.model import BOARD_NAME, BoardPlate, cell_model, paint_board
from hrca.vision.calibration import (
    CharucoBoard,
    camera_from_board,
    hand_eye,
    observe_board,
)

MM = 1e-3
BOARD = CharucoBoard()
#: The printed board's frame on the plate: its top-left corner at the plate's (−x, +y)
#: corner, y down the rows (−y of the plate), z into the plate.
FLIP = quat_exp([np.pi / 2, 0.0, 0.0])


def render_board(T_base_plate: Pose, seed: int = 0):
    """A frame of the twin's camera with the board on a plate at T_base_plate, and the board's
    true pose T_base_board."""
    cell = SimCell.from_seed(seed)
    width, height = BOARD.size
    plate = BoardPlate(T_base_plate, (width, height), (900, 600))
    model = cell_model(cell.scene, cell.tool, plate)
    paint_board(model, BOARD.image(100))
    data = mujoco.MjData(model)
    data.qpos[:] = cell.data.qpos  # the plate has no joints: the same arm pose
    mujoco.mj_forward(model, data)
    twin = SimpleNamespace(model=model, data=data)  # what the camera reads of a cell
    with SimRGBDCamera(twin, np.random.default_rng(seed), None, segmentation=False) as camera:
        frame = camera.capture()
    return frame, T_base_plate @ Pose([-width / 2, height / 2, 0.0], FLIP)


@pytest.mark.parametrize(
    "T_base_plate",
    [
        Pose([0.50, 0.0, 0.13]),  # flat above the bar
        Pose([0.47, -0.02, 0.14], quat_exp([0.25, 0.0, 0.1])),  # tilted towards the camera
    ],
)
def test_extrinsics_from_the_board_at_a_known_pose_match_the_twin(T_base_plate):
    frame, T_base_board = render_board(T_base_plate)
    observation = observe_board(frame.color, frame.intrinsics, BOARD)
    assert observation is not None
    assert observation.n_corners >= 20  # of (9 - 1) × (6 - 1) = 40
    assert observation.rms_reprojection < 0.3  # [px]
    T_base_camera = camera_from_board(observation, T_base_board)
    position, angle = T_base_camera.distance(frame.T_base_camera)
    assert position < 1.5 * MM  # measured: 0.2 and 0.8 mm (docs/localization.md)
    assert np.degrees(angle) < 0.2  # measured: 0.03° and 0.11°


def test_no_board_no_observation():
    cell = SimCell.from_seed(0)
    assert BOARD_NAME not in [cell.model.texture(t).name for t in range(cell.model.ntex)]
    with SimRGBDCamera(cell, np.random.default_rng(0), None, segmentation=False) as camera:
        frame = camera.capture()
    assert observe_board(frame.color, frame.intrinsics, BOARD) is None
    with pytest.raises(InvalidInputError, match="no calibration plate"):
        paint_board(cell.model, BOARD.image(100))


def random_pose(rng, centre, spread, max_angle):
    axis = rng.normal(size=3)
    axis *= rng.uniform(0.0, max_angle) / 2 / np.linalg.norm(axis)
    return Pose(centre + rng.uniform(-spread, spread, 3), quat_exp(axis))


@pytest.mark.parametrize(("noise_mm", "noise_deg"), [(0.0, 0.0), (0.2, 0.1)])
def test_hand_eye_recovers_camera_and_board_on_the_flange(rng, noise_mm, noise_deg):
    T_base_camera = Pose([0.50, -0.26, 0.46], quat_exp([0.95, 0.0, 0.0]))
    T_flange_board = Pose([0.03, -0.05, 0.02], quat_exp([0.1, 0.2, -0.3]))
    down = Pose([0.5, 0.0, 0.30], [0.0, 1.0, 0.0, 0.0])
    flanges, views = [], []
    for _ in range(10):
        wiggle = random_pose(rng, np.zeros(3), 0.05, np.radians(40.0))
        T_base_flange = Pose(down.position + wiggle.position, (down @ wiggle).quaternion)
        seen = T_base_camera.inverse() @ T_base_flange @ T_flange_board
        error = random_pose(rng, np.zeros(3), noise_mm * MM, np.radians(noise_deg))
        flanges.append(T_base_flange)
        views.append(seen @ error)
    result = hand_eye(flanges, views)
    position, angle = result.T_base_camera.distance(T_base_camera)
    if noise_mm == 0.0:
        assert position < 1e-6
        assert angle < 1e-6
        assert result.rms_position < 1e-6
    else:
        assert position < 1 * MM
        assert np.degrees(angle) < 0.2
        assert 0.0 < result.rms_position < 2 * noise_mm * MM
    assert np.linalg.norm(result.T_flange_board.position - T_flange_board.position) < 1 * MM
    assert quat_angle(result.T_flange_board.quaternion, T_flange_board.quaternion) < 0.01


def test_bad_boards_images_and_pose_lists_are_refused():
    with pytest.raises(InvalidInputError, match="marker_length"):
        CharucoBoard(marker_length=0.03)
    with pytest.raises(InvalidInputError, match="dictionary"):
        CharucoBoard(dictionary="DICT_9X9_1")
    k = CameraIntrinsics(640, 480, 615.0, 615.0, 319.5, 239.5)
    with pytest.raises(InvalidInputError, match="uint8"):
        observe_board(np.zeros((480, 640, 3)), k)
    with pytest.raises(InvalidInputError, match="intrinsics"):
        observe_board(np.zeros((240, 640, 3), dtype=np.uint8), k)
    with pytest.raises(InvalidInputError, match="RGB"):
        observe_board(np.zeros((480, 640, 4), dtype=np.uint8), k)
    with pytest.raises(InvalidInputError, match="≥ 3 pairs"):
        hand_eye([Pose()] * 2, [Pose()] * 2)
