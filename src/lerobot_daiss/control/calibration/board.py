"""The calibration board seen by a wrist camera: corners, board pose, reprojection error.

Frames: ``c`` the camera's OpenCV optical frame (x right, y down, z forward), ``m`` the
board (origin at its first inner corner, +z into the board); ``c_T_m`` maps board
coordinates to camera coordinates; metres, pixels. OpenCV does the numerics
(`cv2.findChessboardCorners`, `cv2.solvePnP`, `cv2.projectPoints`).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_daiss.geometry.transform import check_rigid_transform, make_transform


@dataclass(frozen=True)
class ChessboardTarget:
    """A planar chessboard: ``inner_corners`` (columns, rows) spaced ``square_size`` m."""

    inner_corners: tuple[int, int] = (7, 5)
    square_size: float = 0.02

    @property
    def object_points(self) -> np.ndarray:
        """Corner coordinates ``(N, 3)`` in the board frame (m, z = 0), row-major."""
        cols, rows = self.inner_corners
        grid = np.stack(np.meshgrid(np.arange(cols), np.arange(rows)), axis=-1).reshape(-1, 2)
        return np.column_stack((grid * self.square_size, np.zeros(len(grid))))

    def detect(self, image: np.ndarray) -> np.ndarray | None:
        """Sub-pixel corner positions ``(N, 2)`` in an RGB or grey image, or None."""
        grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        found, corners = cv2.findChessboardCorners(grey, self.inner_corners)
        if not found:
            return None
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
        corners = cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), criteria)
        return corners.reshape(-1, 2)

    def detect_oriented(self, image: np.ndarray) -> np.ndarray | None:
        """Like :meth:`detect`, but ordered as :attr:`object_points` on the physical board.

        OpenCV orders the corners by how they lie in the image, so two cameras viewing the
        board from different sides can number them differently. Here the order is fixed by
        the board itself: the board frame is right-handed with +z into the board (its
        printed face towards the camera), and the square between inner corners (0, 0) and
        (1, 1) is the dark one. Needs ``columns + rows`` odd (otherwise a half turn maps the
        pattern onto itself and the origin cannot be told). Returns ``(N, 2)`` px or None.
        """
        cols, rows = self.inner_corners
        if (cols + rows) % 2 == 0:
            raise ValueError(
                f"a {cols}x{rows} inner-corner board looks the same after a half turn; "
                "use an odd number of columns + rows to orient it"
            )
        corners = self.detect(image)
        if corners is None:
            return None
        grid = corners.reshape(rows, cols, 2)
        # Handedness: with the board's +z away from the camera, +x then +y turn clockwise
        # in the image (v down), i.e. the 2-D cross product of the two axes is positive.
        dx, dy = grid[0, -1] - grid[0, 0], grid[-1, 0] - grid[0, 0]
        if dx[0] * dy[1] - dx[1] * dy[0] < 0:
            grid = grid[:, ::-1]
        # Colour: squares whose lower corner (i, j) has i + j even must be dark.
        grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
        centres = 0.25 * (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:])
        u = np.clip(np.rint(centres[..., 0]).astype(int), 0, grey.shape[1] - 1)
        v = np.clip(np.rint(centres[..., 1]).astype(int), 0, grey.shape[0] - 1)
        parity = np.where(np.add.outer(np.arange(rows - 1), np.arange(cols - 1)) % 2, 1.0, -1.0)
        if float(np.sum(parity * grey[v, u])) < 0:  # the "even" squares are the bright ones
            grid = grid[::-1, ::-1]
        return np.ascontiguousarray(grid.reshape(-1, 2))


def estimate_board_pose(
    object_points: np.ndarray, image_points: np.ndarray, camera_matrix, dist_coeffs=None
) -> np.ndarray:
    """``c_T_m`` from board corners (board frame, m) and their pixels, by `cv2.solvePnP`."""
    object_points = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)
    image_points = np.asarray(image_points, dtype=np.float64).reshape(-1, 2)
    if len(object_points) != len(image_points) or len(object_points) < 4:
        raise ValueError(
            f"need ≥ 4 paired points, got {len(object_points)} board and {len(image_points)} image"
        )
    dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, dtype=np.float64)
    ok, rvec, tvec = cv2.solvePnP(
        object_points,
        image_points,
        np.asarray(camera_matrix, np.float64),
        dist,
        flags=cv2.SOLVEPNP_ITERATIVE,
    )
    if not ok:
        raise RuntimeError("solvePnP found no board pose")
    return make_transform(cv2.Rodrigues(rvec)[0], tvec.ravel())


@dataclass(frozen=True, eq=False)
class BoardObservation:
    """One view of the board: the corners, the board pose and how well it fits them."""

    image_points: np.ndarray
    """``(N, 2)`` corner pixels, in the order of the target's ``object_points``."""
    camera_T_board: np.ndarray
    """4×4 pose of the board frame in the camera's OpenCV optical frame (m)."""
    reprojection_rms_px: float
    """RMS distance (px) between the corners and the board reprojected at
    ``camera_T_board``."""


def project_points(points_camera: np.ndarray, camera_matrix, dist_coeffs) -> np.ndarray:
    """Pixels ``(..., 2)`` of points ``(..., 3)`` given in the camera frame (m)."""
    dist = np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, dtype=np.float64)
    flat = np.ascontiguousarray(points_camera, dtype=np.float64).reshape(-1, 3)
    pixels, _ = cv2.projectPoints(
        flat, np.zeros(3), np.zeros(3), np.asarray(camera_matrix, np.float64), dist
    )
    return pixels.reshape(*points_camera.shape[:-1], 2)


def reprojection_rms(
    object_points: np.ndarray,
    image_points: np.ndarray,
    camera_matrix,
    camera_T_board,
    dist_coeffs=None,
) -> float:
    """RMS (px) of ``image_points`` minus ``object_points`` (board frame, m) projected at
    ``camera_T_board`` (`cv2.projectPoints`)."""
    c_T_m = check_rigid_transform(camera_T_board, "camera_T_board")
    points = np.asarray(object_points, dtype=np.float64).reshape(-1, 3) @ c_T_m[:3, :3].T
    residual = project_points(points + c_T_m[:3, 3], camera_matrix, dist_coeffs) - np.asarray(
        image_points, dtype=np.float64
    ).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(residual**2, axis=1))))


def observe_board(
    image: np.ndarray, target: ChessboardTarget, camera_matrix, dist_coeffs=None
) -> BoardObservation | None:
    """Detect ``target`` in ``image`` (oriented by the board itself) and estimate its pose
    in the camera frame; None if the board is not found."""
    corners = target.detect_oriented(image)
    if corners is None:
        return None
    camera_T_board = estimate_board_pose(target.object_points, corners, camera_matrix, dist_coeffs)
    rms = reprojection_rms(
        target.object_points, corners, camera_matrix, camera_T_board, dist_coeffs
    )
    return BoardObservation(corners, camera_T_board, rms)
