"""Hand-eye calibration and the base-to-base transform ``FR3_T_Panda`` (paper eq. 3).

Frames: ``b`` arm base, ``e`` flange (end effector), ``c`` wrist camera (OpenCV optical
frame: x right, y down, z forward), ``m`` the shared calibration board (origin at its first
inner corner, +z into the board). ``x_T_y`` maps coordinates in ``y`` to ``x``; metres.
OpenCV does the numerics (`cv2.calibrateHandEye`, with Horaud's method as in the paper,
`cv2.findChessboardCorners`, `cv2.solvePnP`, `cv2.projectPoints`); an optional joint
refinement of each arm's hand-eye result on all corners uses `scipy.optimize.least_squares`.

The whole procedure from views: :class:`BoardViews` per arm (``"probe"`` = FR3,
``"needle"`` = Panda) → :func:`calibrate_from_views` → :class:`BaseToBaseCalibration`,
which is saved to and loaded from a JSON file (validated: rigid, finite, plausible).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

import cv2
import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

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


def calibrate_base_to_base(
    fr3_base_T_flange: Sequence[np.ndarray],
    fr3_camera_T_board: Sequence[np.ndarray],
    panda_base_T_flange: Sequence[np.ndarray],
    panda_camera_T_board: Sequence[np.ndarray],
    method: str = "horaud",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both hand-eye calibrations against one fixed board, then eq. (3).

    Returns ``(FR3_T_Panda, fr3_e_T_c, panda_e_T_c)``. Eq. (3) is evaluated with each
    arm's board pose averaged over its views, which is the chain for a single view
    with less noise.
    """
    fr3_e_T_c = hand_eye_calibration(fr3_base_T_flange, fr3_camera_T_board, method)
    panda_e_T_c = hand_eye_calibration(panda_base_T_flange, panda_camera_T_board, method)
    fr3_b_T_m = board_in_base(fr3_base_T_flange, fr3_e_T_c, fr3_camera_T_board)
    panda_b_T_m = board_in_base(panda_base_T_flange, panda_e_T_c, panda_camera_T_board)
    return fr3_b_T_m @ invert_transform(panda_b_T_m), fr3_e_T_c, panda_e_T_c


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


class CalibrationError(RuntimeError):
    """A calibration run could not produce a trustworthy result (the message says why)."""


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


def _project(points_camera: np.ndarray, camera_matrix, dist_coeffs) -> np.ndarray:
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
    residual = _project(points + c_T_m[:3, 3], camera_matrix, dist_coeffs) - np.asarray(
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
        return (_project(points, camera_matrix, dist_coeffs) - pixels).ravel()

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


ARMS = ("probe", "needle")
"""Arms by their tool, as in the feature names: the FR3 holds the probe, the Panda the needle."""

MAX_BASE_DISTANCE_M = 5.0
"""A base-to-base distance beyond this is not a plausible work cell."""
MAX_CAMERA_OFFSET_M = 0.5
"""A wrist camera further than this from its flange is not plausibly on the wrist."""
MAX_BOARD_SPREAD_M = 0.005
MAX_BOARD_SPREAD_RAD = np.deg2rad(1.0)
"""Hand-eye results whose board poses disagree by more than these (RMS) are rejected."""

CALIBRATION_FORMAT_VERSION = 1
_CALIBRATION_KEYS = (
    "format_version",
    "fr3_T_panda",
    "flange_T_camera",
    "method",
    "n_views",
    "residuals",
    "timestamp",
)


def _utc_now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _plausible_transform(matrix, name: str, max_translation_m: float) -> np.ndarray:
    matrix = check_rigid_transform(np.array(matrix, dtype=float), name)
    distance = float(np.linalg.norm(matrix[:3, 3]))
    if distance > max_translation_m:
        raise ValueError(
            f"{name} translation is {distance:.3f} m, implausibly far "
            f"(more than {max_translation_m} m)"
        )
    matrix.setflags(write=False)
    return matrix


@dataclass(frozen=True, eq=False)
class BaseToBaseCalibration:
    """The persisted result of the DAISS calibration (hand-eye per arm, then eq. 3).

    Saved as JSON (``save``/``load`` take the file path; the Robot passes LeRobot's
    ``<HF_LEROBOT_CALIBRATION>/robots/<robot name>/<id>.json``). Validated on creation,
    so a loaded or saved calibration is always rigid, finite and plausible.
    """

    fr3_T_panda: np.ndarray
    """4×4 pose of the Panda (needle arm) base frame in the FR3 (probe arm) base frame (m)."""
    flange_T_camera: Mapping[str, np.ndarray]
    """Per arm (``"probe"``, ``"needle"``): 4×4 pose of the wrist camera's OpenCV optical
    frame in that arm's flange frame (m)."""
    method: str = "horaud"
    """Hand-eye method (a key of ``HAND_EYE_METHODS``)."""
    n_views: Mapping[str, int] = field(default_factory=dict)
    """Per arm, the board views the hand-eye calibration used (≥ 3)."""
    residuals: Mapping[str, float] = field(default_factory=dict)
    """Named quality figures, units in the name, e.g. ``"probe.reprojection_rms_px"``,
    ``"probe.board_spread_mm"``, ``"probe.board_spread_deg"``; finite and ≥ 0."""
    timestamp: str = field(default_factory=_utc_now)
    """When the calibration was made, ISO 8601 (UTC)."""

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(
            self,
            "fr3_T_panda",
            _plausible_transform(self.fr3_T_panda, "fr3_T_panda", MAX_BASE_DISTANCE_M),
        )
        if not isinstance(self.flange_T_camera, Mapping) or set(self.flange_T_camera) != set(ARMS):
            raise ValueError(f"flange_T_camera must have exactly the arms {ARMS}")
        set_(
            self,
            "flange_T_camera",
            {
                arm: _plausible_transform(
                    self.flange_T_camera[arm], f"flange_T_camera[{arm!r}]", MAX_CAMERA_OFFSET_M
                )
                for arm in ARMS
            },
        )
        if not isinstance(self.method, str) or self.method not in HAND_EYE_METHODS:
            raise ValueError(
                f"unknown hand-eye method {self.method!r}; choose from {list(HAND_EYE_METHODS)}"
            )
        if not isinstance(self.n_views, Mapping) or set(self.n_views) != set(ARMS):
            raise ValueError(f"n_views must have exactly the arms {ARMS}, got {self.n_views!r}")
        n_views = {}
        for arm in ARMS:
            n = self.n_views[arm]
            if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 3:
                raise ValueError(f"n_views[{arm!r}] must be an integer ≥ 3, got {n!r}")
            n_views[arm] = int(n)
        set_(self, "n_views", n_views)
        if not isinstance(self.residuals, Mapping):
            raise ValueError(f"residuals must be a mapping of name → value, got {self.residuals!r}")
        residuals = {}
        for name, value in self.residuals.items():
            if not isinstance(name, str) or isinstance(value, bool):
                raise ValueError(f"residual {name!r}: {value!r} is not a named number")
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"residual {name!r}: {value!r} is not a number") from None
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"residual {name!r} must be finite and ≥ 0, got {value}")
            residuals[name] = value
        set_(self, "residuals", residuals)
        if not isinstance(self.timestamp, str):
            raise ValueError(f"timestamp must be an ISO 8601 string, got {self.timestamp!r}")
        try:
            datetime.fromisoformat(self.timestamp)
        except ValueError:
            raise ValueError(f"timestamp {self.timestamp!r} is not ISO 8601") from None

    def summary(self) -> str:
        """One line for logs: base-to-base translation (m), yaw (deg), residuals."""
        t = self.fr3_T_panda[:3, 3]
        yaw = np.rad2deg(np.arctan2(self.fr3_T_panda[1, 0], self.fr3_T_panda[0, 0]))
        figures = ", ".join(f"{k}={v:.3g}" for k, v in self.residuals.items())
        return (
            f"fr3_T_panda t=({t[0]:.4f}, {t[1]:.4f}, {t[2]:.4f}) m yaw={yaw:.2f} deg; "
            f"{self.method}, views {self.n_views}; {figures}"
        )

    def to_dict(self) -> dict:
        """Plain-JSON form (matrices as nested lists, row-major)."""
        return {
            "format_version": CALIBRATION_FORMAT_VERSION,
            "fr3_T_panda": self.fr3_T_panda.tolist(),
            "flange_T_camera": {arm: self.flange_T_camera[arm].tolist() for arm in ARMS},
            "method": self.method,
            "n_views": dict(self.n_views),
            "residuals": dict(self.residuals),
            "timestamp": self.timestamp,
        }

    @classmethod
    def from_dict(cls, data) -> BaseToBaseCalibration:
        """Inverse of :meth:`to_dict`; ValueError if anything is missing or invalid."""
        if not isinstance(data, Mapping):
            raise ValueError(f"expected a JSON object, got {type(data).__name__}")
        missing = [k for k in _CALIBRATION_KEYS if k not in data]
        if missing:
            raise ValueError(f"missing keys {missing}")
        if data["format_version"] != CALIBRATION_FORMAT_VERSION:
            raise ValueError(
                f"format_version {data['format_version']!r} is not supported "
                f"(expected {CALIBRATION_FORMAT_VERSION})"
            )
        cameras = data["flange_T_camera"]
        if not isinstance(cameras, Mapping):
            raise ValueError("flange_T_camera must be an object keyed by arm")
        try:
            fr3_T_panda = np.array(data["fr3_T_panda"], dtype=float)
            flange_T_camera = {arm: np.array(m, dtype=float) for arm, m in cameras.items()}
        except (TypeError, ValueError) as exc:
            raise ValueError(f"a transform is not a numeric matrix ({exc})") from None
        return cls(
            fr3_T_panda=fr3_T_panda,
            flange_T_camera=flange_T_camera,
            method=data["method"],
            n_views=data["n_views"],
            residuals=data["residuals"],
            timestamp=data["timestamp"],
        )

    def save(self, path: str | os.PathLike) -> Path:
        """Write the calibration as JSON to ``path`` (parent directories are created; the
        file is replaced atomically). Returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> BaseToBaseCalibration:
        """Read a calibration saved by :meth:`save`.

        Raises FileNotFoundError if there is no file, and ValueError naming the file for
        anything else wrong with it: not JSON, missing keys, a matrix of the wrong shape,
        non-rigid or non-finite, an implausible base-to-base distance (> 5 m) or camera
        offset (> 0.5 m), a bad method, view count, residual or timestamp.
        """
        path = Path(path)
        raw = path.read_bytes()
        try:
            data = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"calibration file {path}: not valid JSON ({exc})") from None
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"calibration file {path}: {exc}") from None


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
