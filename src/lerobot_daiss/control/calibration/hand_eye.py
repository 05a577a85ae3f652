"""Hand-eye calibration of a wrist camera and the board-to-base chain (paper eq. 3).

Frames: ``b`` arm base, ``e`` flange (end effector), ``c`` wrist camera (OpenCV optical
frame), ``m`` the shared calibration board. ``x_T_y`` maps coordinates in ``y`` to ``x``;
metres. OpenCV's `cv2.calibrateHandEye` (Horaud's method, as in the paper, by default)
gives the first estimate; `refine_hand_eye` refines it on all corners with
`scipy.optimize.least_squares`.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from lerobot_daiss.control.calibration.board import project_points
from lerobot_daiss.geometry.transform import check_rigid_transform, invert_transform, make_transform

HAND_EYE_METHODS = {
    "tsai": cv2.CALIB_HAND_EYE_TSAI,
    "park": cv2.CALIB_HAND_EYE_PARK,
    "horaud": cv2.CALIB_HAND_EYE_HORAUD,
    "andreff": cv2.CALIB_HAND_EYE_ANDREFF,
    "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS,
}


def base_to_base_transform(
    fr3_b_T_e, fr3_e_T_c, fr3_c_T_m, panda_c_T_m, panda_e_T_c, panda_b_T_e
) -> np.ndarray:
    """Eq. (3): ``FR3_T_Pan = bTe·eTc·cTm (FR3) · (cTm)⁻¹·(eTc)⁻¹·(bTe)⁻¹ (Panda)``."""
    names = ("fr3_b_T_e", "fr3_e_T_c", "fr3_c_T_m", "panda_c_T_m", "panda_e_T_c", "panda_b_T_e")
    args = (fr3_b_T_e, fr3_e_T_c, fr3_c_T_m, panda_c_T_m, panda_e_T_c, panda_b_T_e)
    t = [check_rigid_transform(a, n) for a, n in zip(args, names, strict=True)]
    return (
        t[0]
        @ t[1]
        @ t[2]
        @ invert_transform(t[3])
        @ invert_transform(t[4])
        @ invert_transform(t[5])
    )


def hand_eye_calibration(
    base_T_flange: Sequence[np.ndarray],
    camera_T_board: Sequence[np.ndarray],
    method: str = "horaud",
) -> np.ndarray:
    """Eye-in-hand calibration: the camera's pose in the flange frame, ``e_T_c`` (4×4).

    ``base_T_flange[i]`` comes from the arm's forward kinematics and ``camera_T_board[i]``
    from board pose estimation at the same instant; the board must not move. Needs at
    least 3 views with rotations about non-parallel axes.
    """
    if method not in HAND_EYE_METHODS:
        raise ValueError(
            f"unknown hand-eye method {method!r}; choose from {list(HAND_EYE_METHODS)}"
        )
    if len(base_T_flange) != len(camera_T_board):
        raise ValueError(
            f"{len(base_T_flange)} flange poses but {len(camera_T_board)} board poses: "
            "they must be paired"
        )
    if len(base_T_flange) < 3:
        raise ValueError(f"hand-eye calibration needs at least 3 views, got {len(base_T_flange)}")
    b_T_e = [check_rigid_transform(t, f"base_T_flange[{i}]") for i, t in enumerate(base_T_flange)]
    c_T_m = [check_rigid_transform(t, f"camera_T_board[{i}]") for i, t in enumerate(camera_T_board)]
    rot, trans = cv2.calibrateHandEye(
        [t[:3, :3] for t in b_T_e],
        [t[:3, 3] for t in b_T_e],
        [t[:3, :3] for t in c_T_m],
        [t[:3, 3] for t in c_T_m],
        method=HAND_EYE_METHODS[method],
    )
    return make_transform(rot, trans.ravel())


def mean_transform(transforms: Sequence[np.ndarray]) -> np.ndarray:
    """Average of rigid transforms: mean translation, chordal-L2 mean rotation."""
    ts = np.stack([check_rigid_transform(t, f"transforms[{i}]") for i, t in enumerate(transforms)])
    rot = Rotation.from_matrix(ts[:, :3, :3]).mean().as_matrix()
    return make_transform(rot, ts[:, :3, 3].mean(axis=0))


def board_in_base(
    base_T_flange: Sequence[np.ndarray], flange_T_camera, camera_T_board: Sequence[np.ndarray]
) -> np.ndarray:
    """The fixed board's pose in an arm's base frame, ``b_T_m``, averaged over views."""
    e_T_c = check_rigid_transform(flange_T_camera, "flange_T_camera")
    return mean_transform(
        [b @ e_T_c @ c for b, c in zip(base_T_flange, camera_T_board, strict=True)]
    )


def refine_hand_eye(
    base_T_flange: Sequence[np.ndarray],
    image_points: np.ndarray,
    object_points: np.ndarray,
    camera_matrix,
    flange_T_camera,
    base_T_board,
    dist_coeffs=None,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Refine a hand-eye solution on the corners of all views together.

    With the flange poses taken as exact, ``flange_T_camera`` and the fixed board's
    ``base_T_board`` (both 4×4, initial values e.g. from :func:`hand_eye_calibration` and
    :func:`board_in_base`) are adjusted to minimise the reprojection error of every corner
    in every view: corner ``k`` of view ``i`` should appear at the projection of
    ``(b_T_e[i] · e_T_c)⁻¹ · b_T_m · X_k``. Levenberg–Marquardt (`scipy.optimize.
    least_squares`) over 12 parameters, projection by `cv2.projectPoints`. The algebraic
    hand-eye methods weigh rotation and translation residuals ad hoc; this is the
    maximum-likelihood estimate for Gaussian pixel noise. Returns ``(flange_T_camera,
    base_T_board, rms px)``.
    """
    b_T_e = np.stack(
        [check_rigid_transform(t, f"base_T_flange[{i}]") for i, t in enumerate(base_T_flange)]
    )
    e_T_b = np.zeros_like(b_T_e)  # the inverses, all views at once
    e_T_b[:, :3, :3] = np.swapaxes(b_T_e[:, :3, :3], 1, 2)
    e_T_b[:, :3, 3] = -np.einsum("vij,vj->vi", e_T_b[:, :3, :3], b_T_e[:, :3, 3])
    e_T_b[:, 3, 3] = 1.0
    e_T_c0 = check_rigid_transform(flange_T_camera, "flange_T_camera")
    b_T_m0 = check_rigid_transform(base_T_board, "base_T_board")
    pixels = np.asarray(image_points, dtype=np.float64).reshape(len(b_T_e), -1, 2)
    board = np.asarray(object_points, dtype=np.float64).reshape(-1, 3)

    def unpack(x):
        e_T_c = make_transform(
            e_T_c0[:3, :3] @ Rotation.from_rotvec(x[:3]).as_matrix(), e_T_c0[:3, 3] + x[3:6]
        )
        b_T_m = make_transform(
            b_T_m0[:3, :3] @ Rotation.from_rotvec(x[6:9]).as_matrix(), b_T_m0[:3, 3] + x[9:]
        )
        return e_T_c, b_T_m

    def residual(x):
        e_T_c, b_T_m = unpack(x)
        c_T_m = invert_transform(e_T_c) @ e_T_b @ b_T_m  # (views, 4, 4)
        points = np.einsum("vij,kj->vki", c_T_m[:, :3, :3], board) + c_T_m[:, None, :3, 3]
        return (project_points(points, camera_matrix, dist_coeffs) - pixels).ravel()

    solution = least_squares(residual, np.zeros(12), method="lm", x_scale="jac")
    e_T_c, b_T_m = unpack(solution.x)
    rms = float(np.sqrt(2.0 * np.mean(solution.fun**2)))
    return e_T_c, b_T_m, rms


def board_pose_spread(
    base_T_flange: Sequence[np.ndarray], flange_T_camera, camera_T_board: Sequence[np.ndarray]
) -> tuple[float, float]:
    """Hand-eye consistency: RMS spread of the board's pose in the base frame over views,
    ``(translation m, rotation rad)``. The board is fixed, so this would be 0 without noise."""
    e_T_c = check_rigid_transform(flange_T_camera, "flange_T_camera")
    b_T_m = np.stack([b @ e_T_c @ c for b, c in zip(base_T_flange, camera_T_board, strict=True)])
    mean = mean_transform(list(b_T_m))
    translation = np.linalg.norm(b_T_m[:, :3, 3] - mean[:3, 3], axis=1)
    relative = Rotation.from_matrix(np.swapaxes(b_T_m[:, :3, :3], 1, 2) @ mean[:3, :3])
    return float(np.sqrt(np.mean(translation**2))), float(
        np.sqrt(np.mean(relative.magnitude() ** 2))
    )
