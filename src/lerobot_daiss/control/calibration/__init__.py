"""The DAISS calibration: per-arm hand-eye against one shared board, then ``FR3_T_Panda``.

One entry point: :func:`calibrate_from_views` (one :class:`BoardViews` per arm) →
:class:`BaseToBaseCalibration`, saved to and loaded from JSON. The robots' ``calibrate()``
collect the views (`lerobot_daiss.sim.calibration_rig` in simulation, hand-guided views on
the real arms). Modules, one concern each: `board` (the board seen by a wrist camera),
`hand_eye` (hand-eye maths and the chain of paper eq. 3), `result` (the saved result and
its validation), `pipeline` (the entry point).
"""

from lerobot_daiss.control.calibration.board import (
    BoardObservation,
    ChessboardTarget,
    estimate_board_pose,
    observe_board,
    reprojection_rms,
)
from lerobot_daiss.control.calibration.hand_eye import (
    HAND_EYE_METHODS,
    base_to_base_transform,
    hand_eye_calibration,
    refine_hand_eye,
)
from lerobot_daiss.control.calibration.pipeline import (
    BoardViews,
    CalibrationError,
    calibrate_from_views,
)
from lerobot_daiss.control.calibration.result import ARMS, BaseToBaseCalibration

__all__ = [
    "ARMS",
    "HAND_EYE_METHODS",
    "BaseToBaseCalibration",
    "BoardObservation",
    "BoardViews",
    "CalibrationError",
    "ChessboardTarget",
    "base_to_base_transform",
    "calibrate_from_views",
    "estimate_board_pose",
    "hand_eye_calibration",
    "observe_board",
    "refine_hand_eye",
    "reprojection_rms",
]
