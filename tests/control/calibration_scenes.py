"""Synthetic calibration scenes: a K camera on each arm's wrist viewing one fixed board.

Noise model (stated): chessboard corners detected with 0.3 px (1σ) Gaussian pixel noise
on a 640×480 camera (f = 600 px); optionally arm forward kinematics with 0.05 mm / 0.01°
(1σ) noise; views at 0.3–0.45 m from an 8×5 board of 30 mm squares.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_daiss.control.calibration import (
    BoardObservation,
    BoardViews,
    ChessboardTarget,
    estimate_board_pose,
    reprojection_rms,
)
from lerobot_daiss.geometry import invert_transform, make_transform

K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
ORIENTED = ChessboardTarget(inner_corners=(8, 5), square_size=0.03)
PIXEL_NOISE = 0.3
FK_NOISE_M, FK_NOISE_RAD = 5e-5, np.deg2rad(0.01)


def random_transform(rng, translation_scale):
    return make_transform(
        Rotation.random(random_state=rng).as_matrix(), translation_scale * rng.standard_normal(3)
    )


def look_at(camera_pos, target):
    """Camera pose (z forward) in the frame of ``target`` looking at it."""
    z = target - camera_pos
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    return make_transform(np.column_stack((x, np.cross(z, x), z)), camera_pos)


def project(target, camera_T_board):
    """Exact pixels ``(N, 2)`` of ``target``'s corners seen by the K camera."""
    pts = target.object_points @ camera_T_board[:3, :3].T + camera_T_board[:3, 3]
    pixels = pts @ K.T
    return pixels[:, :2] / pixels[:, 2:]


def observe_views(rng, base_T_board, flange_T_camera, n_views, moved_after=None, fk_noise=False):
    """BoardViews of noisy corner pixels; the board jumps 2 cm after ``moved_after`` views;
    with ``fk_noise`` the flange poses are read with the forward-kinematics noise."""
    flanges, observations = [], []
    board = base_T_board.copy()
    while len(flanges) < n_views:
        if moved_after is not None and len(flanges) == moved_after:
            board = board @ make_transform(np.eye(3), [0.02, 0.0, 0.0])
        base_T_flange, camera_T_board = _random_view(rng, board, flange_T_camera)
        pixels = project(ORIENTED, camera_T_board)
        if np.any(pixels < 0) or np.any(pixels[:, 0] > 639) or np.any(pixels[:, 1] > 479):
            continue
        pixels = pixels + PIXEL_NOISE * rng.standard_normal(pixels.shape)
        pose = estimate_board_pose(ORIENTED.object_points, pixels, K)
        rms = reprojection_rms(ORIENTED.object_points, pixels, K, pose)
        if fk_noise:
            base_T_flange = base_T_flange @ make_transform(
                Rotation.from_rotvec(FK_NOISE_RAD * rng.standard_normal(3)).as_matrix(),
                FK_NOISE_M * rng.standard_normal(3),
            )
        flanges.append(base_T_flange)
        observations.append(BoardObservation(pixels, pose, rms))
    return BoardViews(tuple(flanges), tuple(observations), ORIENTED.object_points, K, n_views)


def _random_view(rng, base_T_board, flange_T_camera):
    centre = base_T_board[:3, 3] + base_T_board[:3, :3] @ ORIENTED.object_points.mean(axis=0)
    normal = base_T_board[:3, :3] @ np.array([0.0, 0.0, -1.0])
    direction = normal + 0.6 * rng.standard_normal(3)
    direction /= np.linalg.norm(direction)
    roll = make_transform(Rotation.from_rotvec([0, 0, rng.uniform(-0.6, 0.6)]).as_matrix(), 0)
    base_T_camera = look_at(centre + rng.uniform(0.3, 0.45) * direction, centre) @ roll
    return base_T_camera @ invert_transform(flange_T_camera), (
        invert_transform(base_T_camera) @ base_T_board
    )


def scenario(seed, random_cell=False):
    """``(rng, fr3_T_panda, flange_T_camera per arm, base_T_board per arm)`` of a fixed
    work cell, or with ``random_cell`` one whose Panda base is drawn about 1 m across from
    the FR3, facing it."""
    rng = np.random.default_rng(seed)
    if random_cell:
        fr3_T_panda = make_transform(
            Rotation.from_euler("z", np.pi + rng.uniform(-0.3, 0.3)).as_matrix(),
            [1.0 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.02, 0.02)],
        )
    else:
        fr3_T_panda = make_transform(Rotation.from_euler("z", -2.44).as_matrix(), [1.0, 0.4, 0.0])
    fr3_T_board = make_transform(
        Rotation.from_euler("xz", [np.pi, 0.2]).as_matrix(), [0.7, -0.2, 0]
    )
    cameras = {
        "probe": make_transform(
            Rotation.from_euler("xyz", [0.05, -0.1, 1.6]).as_matrix(), [0.05, -0.02, 0.04]
        ),
        "needle": make_transform(
            Rotation.from_euler("xyz", [-0.1, 0.05, -1.5]).as_matrix(), [0.06, 0.03, 0.05]
        ),
    }
    boards = {"probe": fr3_T_board, "needle": invert_transform(fr3_T_panda) @ fr3_T_board}
    return rng, fr3_T_panda, cameras, boards
