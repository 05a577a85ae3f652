"""The board seen by a camera: corner detection, orientation, pose and reprojection error."""

import cv2
import numpy as np
import pytest
from calibration_scenes import ORIENTED, K, project
from scipy.spatial.transform import Rotation

from lerobot_daiss.control.calibration import (
    ChessboardTarget,
    estimate_board_pose,
    reprojection_rms,
)
from lerobot_daiss.geometry import make_transform, rotation_error, translation_error

BOARD = ChessboardTarget(inner_corners=(7, 5), square_size=0.03)


def test_chessboard_detection_and_pnp_on_a_rendered_board():
    # Draw a board (8×6 squares → 7×5 inner corners) and view it through a homography.
    square_px = 40
    board_img = np.full((6 * square_px + 80, 8 * square_px + 80), 255, np.uint8)
    for r in range(6):
        for c in range(8):
            if (r + c) % 2 == 0:
                y, x = 40 + r * square_px, 40 + c * square_px
                board_img[y : y + square_px, x : x + square_px] = 0
    camera_T_board = make_transform(
        Rotation.from_euler("xy", [0.2, -0.15]).as_matrix(), [-0.09, -0.06, 0.5]
    )
    # Board-plane (m) → image homography of this pose; board pixels → board metres.
    metres_per_px = BOARD.square_size / square_px
    board_px_to_m = np.array(
        [
            [metres_per_px, 0, -(40 + square_px) * metres_per_px],
            [0, metres_per_px, -(40 + square_px) * metres_per_px],
            [0, 0, 1],
        ]
    )
    r, t = camera_T_board[:3, :3], camera_T_board[:3, 3]
    homography = K @ np.column_stack((r[:, 0], r[:, 1], t)) @ board_px_to_m
    image = cv2.warpPerspective(board_img, homography, (640, 480), borderValue=255)
    corners = BOARD.detect(image)
    assert corners is not None and len(corners) == 35
    est = estimate_board_pose(BOARD.object_points, corners, K)
    assert translation_error(est, camera_T_board) < 2e-3
    assert np.rad2deg(rotation_error(est, camera_T_board)) < 0.5
    assert BOARD.detect(np.full((480, 640), 128, np.uint8)) is None


def draw_board(target, square_px=40, margin_px=40):
    """A flat image of ``target`` (dark square between inner corners (0,0)-(1,1)) and the
    3×3 map from board-plane metres to its pixels."""
    cols, rows = target.inner_corners
    shape = ((rows + 1) * square_px + 2 * margin_px, (cols + 1) * square_px + 2 * margin_px)
    image = np.full(shape, 255, np.uint8)
    for r in range(rows + 1):
        for c in range(cols + 1):
            if (r + c) % 2 == 0:
                y, x = margin_px + r * square_px, margin_px + c * square_px
                image[y : y + square_px, x : x + square_px] = 0
    origin = margin_px + square_px - 0.5  # inner corner (0, 0); pixel centres at integers
    px_per_m = square_px / target.square_size
    metres_to_px = np.array([[px_per_m, 0, origin], [0, px_per_m, origin], [0, 0, 1.0]])
    return image, metres_to_px


def view_board(target, camera_T_board, size=(480, 640)):
    """The board seen by the K camera at ``camera_T_board`` (a plane homography)."""
    image, metres_to_px = draw_board(target)
    r, t = camera_T_board[:3, :3], camera_T_board[:3, 3]
    homography = K @ np.column_stack((r[:, 0], r[:, 1], t)) @ np.linalg.inv(metres_to_px)
    return cv2.warpPerspective(image, homography, size[::-1], borderValue=255)


def tilted_view(roll_deg):
    centre = ORIENTED.object_points.mean(axis=0)
    rotation = Rotation.from_euler("zx", [roll_deg, 15], degrees=True).as_matrix()
    return make_transform(rotation, [0.0, 0.0, 0.55] - rotation @ centre)


@pytest.mark.parametrize("roll_deg", [0, 90, 180, 270, 200])
def test_detect_oriented_numbers_corners_by_the_board(roll_deg):
    camera_T_board = tilted_view(roll_deg)
    corners = ORIENTED.detect_oriented(view_board(ORIENTED, camera_T_board))
    assert corners is not None
    assert np.abs(corners - project(ORIENTED, camera_T_board)).max() < 0.3


@pytest.mark.parametrize("order", ["as is", "half turn", "rows mirrored", "columns mirrored"])
def test_detect_oriented_undoes_any_detector_order(monkeypatch, order):
    # Whatever order the detector returns the grid in, the board's own order comes back.
    camera_T_board = tilted_view(200)
    expected = project(ORIENTED, camera_T_board)
    grid = expected.reshape(5, 8, 2)
    permuted = {
        "as is": grid,
        "half turn": grid[::-1, ::-1],
        "rows mirrored": grid[:, ::-1],
        "columns mirrored": grid[::-1, :],
    }[order].reshape(-1, 2)
    monkeypatch.setattr(ChessboardTarget, "detect", lambda self, image: permuted.copy())
    corners = ORIENTED.detect_oriented(view_board(ORIENTED, camera_T_board))
    np.testing.assert_allclose(corners, expected)


def test_detect_oriented_needs_a_board_without_half_turn_symmetry():
    with pytest.raises(ValueError, match="half turn"):
        BOARD.detect_oriented(np.zeros((48, 64), np.uint8))
    assert ORIENTED.detect_oriented(np.full((480, 640), 128, np.uint8)) is None


def test_reprojection_rms_measures_pixel_offsets():
    camera_T_board = make_transform(np.eye(3), [-0.1, -0.06, 0.5])
    exact = project(ORIENTED, camera_T_board)
    assert reprojection_rms(ORIENTED.object_points, exact, K, camera_T_board) < 1e-9
    shifted = exact + [3.0, 4.0]
    assert reprojection_rms(ORIENTED.object_points, shifted, K, camera_T_board) == pytest.approx(5)
