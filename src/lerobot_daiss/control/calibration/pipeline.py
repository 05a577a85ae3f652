"""The DAISS calibration from board views: hand-eye per arm, then ``FR3_T_Panda`` (eq. 3).

The one entry point, used by the robots' ``calibrate()`` (simulated and real): collect one
:class:`BoardViews` per arm (``"probe"`` = FR3, ``"needle"`` = Panda) and call
:func:`calibrate_from_views`, which returns a validated :class:`BaseToBaseCalibration`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from lerobot_daiss.control.calibration.board import BoardObservation
from lerobot_daiss.control.calibration.hand_eye import (
    board_in_base,
    board_pose_spread,
    hand_eye_calibration,
    refine_hand_eye,
)
from lerobot_daiss.control.calibration.result import ARMS, BaseToBaseCalibration
from lerobot_daiss.geometry.transform import invert_transform

MAX_BOARD_SPREAD_M = 0.005
MAX_BOARD_SPREAD_RAD = np.deg2rad(1.0)
"""Hand-eye results whose board poses disagree by more than these (RMS) are rejected."""


class CalibrationError(RuntimeError):
    """A calibration run could not produce a trustworthy result (the message says why)."""


@dataclass(frozen=True, eq=False)
class BoardViews:
    """One arm's calibration data: paired flange poses and board observations."""

    base_T_flange: tuple[np.ndarray, ...]
    """4×4 flange poses in the arm's base frame (forward kinematics), one per used view."""
    observations: tuple[BoardObservation, ...]
    """The board seen by the wrist camera at the same instants."""
    object_points: np.ndarray
    """``(N, 3)`` board corners in the board frame (m)."""
    camera_matrix: np.ndarray
    """3×3 intrinsics (px) of the wrist camera images; no lens distortion assumed."""
    n_attempted: int
    """Views tried, including those where the board was not usable."""
    rejected: tuple[str, ...] = ()
    """Why each unused view was dropped, e.g. ``"view 3: board not found"``."""

    @property
    def n_used(self) -> int:
        return len(self.base_T_flange)

    @property
    def camera_T_board(self) -> list[np.ndarray]:
        return [o.camera_T_board for o in self.observations]

    @property
    def image_points(self) -> np.ndarray:
        """``(views, N, 2)`` corner pixels."""
        return np.stack([o.image_points for o in self.observations])


def calibrate_from_views(
    views: Mapping[str, BoardViews],
    method: str = "horaud",
    refine: bool = True,
    max_board_spread_m: float = MAX_BOARD_SPREAD_M,
    max_board_spread_rad: float = MAX_BOARD_SPREAD_RAD,
) -> BaseToBaseCalibration:
    """Hand-eye per arm and eq. (3) from both arms' board views (``"probe"``, ``"needle"``).

    Per arm: OpenCV's hand-eye (``method``) gives ``flange_T_camera``, the views give the
    board's pose in the base frame (averaged); with ``refine`` both are then refined on
    all corners (:func:`refine_hand_eye`). ``fr3_T_panda = fr3_T_board · panda_T_board⁻¹``,
    which is eq. (3). Raises CalibrationError if an arm's board poses in its base frame
    disagree by more than the spread limits (a bad fit: too little rotation between
    views, a moved board, wrong pairing).
    """
    if set(views) != set(ARMS):
        raise ValueError(f"need board views for exactly the arms {ARMS}, got {list(views)}")
    flange_T_camera, base_T_board, residuals = {}, {}, {}
    for arm in ARMS:
        v = views[arm]
        e_T_c = hand_eye_calibration(v.base_T_flange, v.camera_T_board, method)
        b_T_m = board_in_base(v.base_T_flange, e_T_c, v.camera_T_board)
        if refine:
            e_T_c, b_T_m, rms = refine_hand_eye(
                v.base_T_flange, v.image_points, v.object_points, v.camera_matrix, e_T_c, b_T_m
            )
        else:
            per_view = np.array([o.reprojection_rms_px for o in v.observations])
            rms = float(np.sqrt(np.mean(per_view**2)))
        spread_m, spread_rad = board_pose_spread(v.base_T_flange, e_T_c, v.camera_T_board)
        if spread_m > max_board_spread_m or spread_rad > max_board_spread_rad:
            raise CalibrationError(
                f"{arm} arm: the board's pose in the base frame varies by "
                f"{spread_m * 1e3:.2f} mm / {np.rad2deg(spread_rad):.3f} deg RMS over "
                f"{v.n_used} views (limits {max_board_spread_m * 1e3:.1f} mm / "
                f"{np.rad2deg(max_board_spread_rad):.2f} deg): the hand-eye fit is unreliable"
            )
        flange_T_camera[arm], base_T_board[arm] = e_T_c, b_T_m
        residuals[f"{arm}.reprojection_rms_px"] = rms
        residuals[f"{arm}.board_spread_mm"] = spread_m * 1e3
        residuals[f"{arm}.board_spread_deg"] = float(np.rad2deg(spread_rad))
    return BaseToBaseCalibration(
        fr3_T_panda=base_T_board["probe"] @ invert_transform(base_T_board["needle"]),
        flange_T_camera=flange_T_camera,
        method=method,
        n_views={arm: views[arm].n_used for arm in ARMS},
        residuals=residuals,
    )
