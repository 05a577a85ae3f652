"""The DAISS calibration, run in simulation: hand-eye per arm against the board, then eq. (3).

What the real procedure does, on the MuJoCo scene: each arm in turn is driven (through the
:class:`~lerobot_daiss.sim.cartesian_controller.CartesianController`, physics stepping)
to ``n_views`` viewpoints of the chessboard plate on the table, waits until it is still,
and at each one records its flange pose from forward kinematics (``base_T_flange``) and
the board's pose seen by its wrist camera (``camera_T_board``, from the rendered image:
OpenCV corner detection + PnP). The views are then solved by
:func:`~lerobot_daiss.control.calibration.calibrate_from_views` (OpenCV hand-eye, Horaud's
method by default, refined on all corners, and the base-to-base chain) into
``fr3_T_panda``.

Only the images and the flange poses enter the estimate. Aiming the cameras uses the
nominal board placement and camera mount (as an operator teaching viewpoints would); the
scene's ground truth (``DaissScene.fr3_T_panda``, ``flange_T_camera``) is for tests only.

Frames: ``world`` = FR3 base; each arm's ``base`` and ``flange``; ``camera`` = the wrist
camera's OpenCV optical frame (x right, y down, z forward); ``board`` = the chessboard
frame (:data:`~lerobot_daiss.sim.scene.CALIBRATION_BOARD`). ``a_T_b`` maps ``b`` to ``a``.
Metres and radians.

While one arm views the board the other is parked (raised, drawn back) out of its sight.
The scene's state (joints, velocities, servo targets, time) is saved before and restored
after each arm's views, so a run leaves the scene as it found it (the arms "teleport"
back); run it before an episode, with the needle out of the gel. About 2.5 s on one CPU
core for 12 views per arm at 480 x 640.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from lerobot_daiss.control.calibration import (
    ARMS,
    BaseToBaseCalibration,
    BoardViews,
    CalibrationError,
    ChessboardTarget,
    calibrate_from_views,
    observe_board,
)
from lerobot_daiss.geometry import (
    invert_transform,
    make_transform,
    pose_to_transform,
    rotation_error,
    transform_to_pose,
    translation_error,
)
from lerobot_daiss.sim.cartesian_controller import CartesianController
from lerobot_daiss.sim.scene import ARM_SPECS, CALIBRATION_BOARD, N_ARM_JOINTS, DaissScene

logger = logging.getLogger(__name__)

CALIBRATION_IMAGE_SIZE = (480, 640)
"""Wrist-camera image size ``(height, width)`` px for calibration only (the policy's
images are much smaller): the 25 mm squares are about 20 px at the planned 0.32-0.4 m."""
SUPERSAMPLE = 2
"""Calibration images are rendered this many times larger, multisampled, and
area-averaged down (:meth:`DaissScene.render_antialiased`)."""
DEFAULT_N_VIEWS = 12
"""Board views per arm."""
MAX_VIEW_RMS_PX = 0.5
"""A view whose board fit leaves a larger reprojection RMS (px) is dropped (clean views
fit to about 0.05 px)."""

ImageFilter = Callable[[str, int, np.ndarray], np.ndarray]
"""``(arm, view index, rgb image) -> image``: a hook between rendering and detection
(tests use it to corrupt images)."""


@dataclass(frozen=True)
class ViewPlan:
    """How one arm's wrist camera is placed around the board.

    The nominal view is the arm's ready tool orientation turned by ``yaw_deg`` about the
    world vertical. Each view then puts the camera on a sphere round the board centre at
    a distance, an elevation (angle from the board normal) and an azimuth (swept round
    the nominal one), turns the camera by the least rotation that points its aim ray at
    the board centre, and rolls it about that ray. Azimuth, elevation and roll turn the
    camera about three different axes: the rotation diversity hand-eye calibration needs.
    """

    aim: tuple[float, float]
    """Where the board centre should appear: fractions of (width, height), away from the
    arm's own tool in the image."""
    yaw_deg: float
    """Turn of the ready tool orientation about the world vertical (deg) giving the
    nominal view, with the camera facing the board from the arm's side."""
    azimuth_spread_deg: float = 35.0
    """The camera's azimuth round the board normal is swept over the nominal ± this."""
    elevation_deg: tuple[float, float] = (15.0, 45.0)
    """Range of the camera's angle from the board normal (deg): steep enough for accurate
    corners, oblique enough for the board's pose to be well determined."""
    roll_spread_deg: float = 25.0
    """Roll about the aim ray within ± this (deg)."""
    distance_m: tuple[float, float] = (0.32, 0.4)
    """Range of the camera → board-centre distance (m)."""


VIEW_PLANS = {
    "probe": ViewPlan(aim=(0.28, 0.45), yaw_deg=0.0),
    "needle": ViewPlan(aim=(0.72, 0.42), yaw_deg=140.0),
}
"""Default plans for the scene's layout (board beside the phantom on the world -y side)."""

PARK_RETRACT_M = 0.15
PARK_RAISE_M = 0.1
"""While one arm views the board, the other is parked out of its sight: its tool tip is
drawn back this far horizontally towards its own base and raised this much (m)."""

# An arm has settled when its IK command has converged on the target (or stopped moving:
# the target is out of reach) and its joints are still.
_SETTLE_MIN_TICKS = 10
_SETTLE_MAX_TICKS = 240
_SETTLE_JOINT_SPEED = 2e-3  # rad/s
_SETTLE_POSITION_M = 5e-4
_SETTLE_ANGLE_RAD = np.deg2rad(0.1)


def _ready_world_T_tip(scene: DaissScene, arm: str) -> np.ndarray:
    """World pose of the arm's tool tip at its nominal ready joints (FK on scratch data)."""
    model = scene.model
    spec = ARM_SPECS[arm]
    data = mujoco.MjData(model)
    data.qpos[:] = scene.data.qpos
    for i, q in enumerate(spec.ready_q, start=1):
        data.qpos[model.joint(f"{spec.prefix}joint{i}").qposadr[0]] = q
    mujoco.mj_kinematics(model, data)
    site = model.site(spec.prefix + spec.tip_site).id
    return make_transform(data.site_xmat[site].reshape(3, 3), data.site_xpos[site])


def plan_views(
    scene: DaissScene,
    arm: str,
    n_views: int = DEFAULT_N_VIEWS,
    *,
    image_size: tuple[int, int] = CALIBRATION_IMAGE_SIZE,
    plan: ViewPlan | None = None,
    seed: int | None = None,
    board: ChessboardTarget = CALIBRATION_BOARD,
) -> list[np.ndarray]:
    """Tool-tip targets ``base_T_tip`` (4×4, the arm's base frame) of ``n_views`` board views.

    ``seed`` jitters the views (azimuth, elevation, roll, distance); None gives the
    nominal set.
    """
    plan = plan or VIEW_PLANS[arm]
    height, width = image_size
    camera = ARM_SPECS[arm].wrist_camera
    world_T_tip = pose_to_transform(*scene.tool_pose(arm, "world"))
    tip_T_camera = invert_transform(world_T_tip) @ scene.world_T_camera(camera)
    ready_rotation = _ready_world_T_tip(scene, arm)[:3, :3]
    world_T_board = scene.world_T_board()
    centre = world_T_board[:3, :3] @ board.object_points.mean(axis=0) + world_T_board[:3, 3]
    aim = np.linalg.solve(
        scene.camera_intrinsics(camera, height, width),
        [plan.aim[0] * (width - 1), plan.aim[1] * (height - 1), 1.0],
    )
    aim /= np.linalg.norm(aim)  # the aim ray, camera frame

    nominal = Rotation.from_euler("z", np.deg2rad(plan.yaw_deg)).as_matrix() @ ready_rotation
    nominal_camera = nominal @ tip_T_camera[:3, :3]
    nominal_ray = nominal_camera @ aim  # camera → board, world frame
    normal = -world_T_board[:3, 2]  # out of the printed face, towards the cameras
    e1 = -nominal_ray - (-nominal_ray @ normal) * normal
    e1 /= np.linalg.norm(e1)  # azimuth 0: the nominal view's side of the board
    e2 = np.cross(normal, e1)

    k = np.arange(n_views)
    jitter = (
        np.zeros((4, n_views))
        if seed is None
        else np.random.default_rng(seed).uniform(-1.0, 1.0, (4, n_views))
    )

    def spread(sequence, low, high, j):  # a low-discrepancy sequence in [low, high]
        return low + (high - low) * np.clip(sequence % 1.0 + 0.1 * j, 0.0, 1.0)

    azimuth = np.deg2rad(
        plan.azimuth_spread_deg * (2.0 * np.clip((k + 0.5 + 0.3 * jitter[0]) / n_views, 0, 1) - 1)
    )
    elevation = np.deg2rad(spread(k * 0.618034 + 0.5, *plan.elevation_deg, jitter[1]))
    roll = np.deg2rad(
        spread(k * 0.381966 + 0.25, -plan.roll_spread_deg, plan.roll_spread_deg, jitter[2])
    )
    distance = spread(k * 0.7548777 + 0.5, *plan.distance_m, jitter[3])

    outward = np.cos(elevation)[:, None] * normal + np.sin(elevation)[:, None] * (
        np.cos(azimuth)[:, None] * e1 + np.sin(azimuth)[:, None] * e2
    )  # board centre → camera, unit
    ray = -outward
    axis = np.cross(nominal_ray, ray)
    angle = np.arctan2(np.linalg.norm(axis, axis=1), ray @ nominal_ray)
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    turn = Rotation.from_rotvec(roll[:, None] * ray) * Rotation.from_rotvec(angle[:, None] * axis)
    world_R_camera = turn.as_matrix() @ nominal_camera
    world_R_tip = world_R_camera @ tip_T_camera[:3, :3].T
    camera_pos = centre + distance[:, None] * outward
    tip_pos = camera_pos - world_R_tip @ tip_T_camera[:3, 3]
    base_T_world = invert_transform(scene.world_T_base(arm))
    return [base_T_world @ make_transform(r, p) for r, p in zip(world_R_tip, tip_pos, strict=True)]


def _settle(scene: DaissScene, controller: CartesianController, arm: str, base_T_tip) -> int:
    """Drive ``arm`` towards ``base_T_tip`` until the IK has converged (or stalled) and the
    joints are at rest; returns the control ticks taken."""
    target = transform_to_pose(base_T_tip)
    prefix = ARM_SPECS[arm].prefix
    dofs = [scene.model.joint(f"{prefix}joint{i}").dofadr[0] for i in range(1, N_ARM_JOINTS + 1)]
    last = None
    for tick in range(1, _SETTLE_MAX_TICKS + 1):
        controller.step({arm: target})
        commanded = pose_to_transform(*controller.commanded_tool_pose(arm))
        converged = (
            translation_error(commanded, base_T_tip) < _SETTLE_POSITION_M
            and rotation_error(commanded, base_T_tip) < _SETTLE_ANGLE_RAD
        )
        stalled = last is not None and translation_error(commanded, last) < 1e-6
        last = commanded
        speed = np.abs(scene.data.qvel[dofs]).max()
        if tick >= _SETTLE_MIN_TICKS and (converged or stalled) and speed < _SETTLE_JOINT_SPEED:
            return tick
    return _SETTLE_MAX_TICKS


def park_target(scene: DaissScene, arm: str) -> np.ndarray:
    """Tool-tip target ``base_T_tip`` (4×4, the arm's base frame) that parks ``arm``: its
    current tip pose drawn back towards its base and raised (same orientation)."""
    base_T_tip = pose_to_transform(*scene.tool_pose(arm, "base"))
    horizontal = base_T_tip[:3, 3] * [1.0, 1.0, 0.0]
    back = horizontal / max(float(np.linalg.norm(horizontal)), 1e-9)
    base_T_tip[:3, 3] += PARK_RAISE_M * np.array([0.0, 0.0, 1.0]) - PARK_RETRACT_M * back
    return base_T_tip


def collect_board_views(
    scene: DaissScene,
    arm: str,
    n_views: int = DEFAULT_N_VIEWS,
    *,
    image_size: tuple[int, int] = CALIBRATION_IMAGE_SIZE,
    plan: ViewPlan | None = None,
    seed: int | None = None,
    supersample: int = SUPERSAMPLE,
    max_rms_px: float = MAX_VIEW_RMS_PX,
    image_filter: ImageFilter | None = None,
    controller: CartesianController | None = None,
) -> BoardViews:
    """Drive ``arm`` through its planned views and observe the board at each.

    Views where the board is not found, or fits worse than ``max_rms_px``, are dropped
    (``BoardViews.rejected`` says why). The arm is left at its last view; see
    :func:`calibrate_in_sim` for the state-preserving run.
    """
    if n_views < 3:
        raise ValueError(f"hand-eye calibration needs at least 3 views per arm, got {n_views}")
    controller = controller or CartesianController(scene)
    controller.reset()
    height, width = image_size
    camera = ARM_SPECS[arm].wrist_camera
    camera_matrix = scene.camera_intrinsics(camera, height, width)
    flanges, observations, rejected = [], [], []
    targets = plan_views(scene, arm, n_views, image_size=image_size, plan=plan, seed=seed)
    for i, base_T_tip in enumerate(targets):
        _settle(scene, controller, arm, base_T_tip)
        image = scene.render_antialiased(camera, height, width, supersample)
        if image_filter is not None:
            image = image_filter(arm, i, image)
        observation = observe_board(image, CALIBRATION_BOARD, camera_matrix)
        if observation is None:
            rejected.append(f"view {i}: board not found")
        elif observation.reprojection_rms_px > max_rms_px:
            rejected.append(
                f"view {i}: reprojection RMS {observation.reprojection_rms_px:.2f} px "
                f"> {max_rms_px} px"
            )
        else:
            flanges.append(scene.base_T_flange(arm))
            observations.append(observation)
    return BoardViews(
        base_T_flange=tuple(flanges),
        observations=tuple(observations),
        object_points=CALIBRATION_BOARD.object_points,
        camera_matrix=camera_matrix,
        n_attempted=n_views,
        rejected=tuple(rejected),
    )


def calibrate_in_sim(
    scene: DaissScene,
    n_views: int = DEFAULT_N_VIEWS,
    *,
    image_size: tuple[int, int] = CALIBRATION_IMAGE_SIZE,
    method: str = "horaud",
    refine: bool = True,
    seed: int | None = None,
    min_views: int | None = None,
    supersample: int = SUPERSAMPLE,
    max_rms_px: float = MAX_VIEW_RMS_PX,
    image_filter: ImageFilter | None = None,
    plans: Mapping[str, ViewPlan] | None = None,
) -> BaseToBaseCalibration:
    """The full calibration on ``scene``: both arms' board views, hand-eye, eq. (3).

    Each arm in turn views the board ``n_views`` times (the other parked out of sight),
    then the scene's state is put back as it was. Returns the
    :class:`~lerobot_daiss.control.calibration.BaseToBaseCalibration` (``fr3_T_panda``,
    per-arm ``flange_T_camera``, views used, residuals: per-arm reprojection RMS px and
    board-pose spread) of :func:`~lerobot_daiss.control.calibration.calibrate_from_views`
    (``method``, ``refine``). ``seed`` jitters the viewpoints (None: the nominal ones).

    Raises ValueError for fewer than 3 views, CalibrationError if an arm's board was
    usable in fewer than ``min_views`` views (default: three quarters of ``n_views``, at
    least 3; the message lists why each view was dropped), if the needle is in the gel,
    or if a hand-eye fit is poor.
    """
    if n_views < 3:
        raise ValueError(f"hand-eye calibration needs at least 3 views per arm, got {n_views}")
    min_views = max(3, int(np.ceil(0.75 * n_views))) if min_views is None else int(min_views)
    if not 3 <= min_views <= n_views:
        raise ValueError(f"min_views must be in [3, n_views = {n_views}], got {min_views}")
    if scene.needle_tissue.inserted:
        raise CalibrationError("the needle is in the gel: withdraw it before calibrating")
    plans = VIEW_PLANS if plans is None else plans
    model, data = scene.model, scene.data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    saved = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, saved, spec)
    controller = CartesianController(scene)
    views = {}
    try:
        for n, arm in enumerate(ARMS):
            other = ARMS[1 - n]
            controller.reset()
            _settle(scene, controller, other, park_target(scene, other))
            v = collect_board_views(
                scene,
                arm,
                n_views,
                image_size=image_size,
                plan=plans[arm],
                seed=None if seed is None else seed * len(ARMS) + n,
                supersample=supersample,
                max_rms_px=max_rms_px,
                image_filter=image_filter,
                controller=controller,
            )
            mujoco.mj_setState(model, data, saved, spec)
            mujoco.mj_forward(model, data)
            logger.info(
                "%s arm: board used in %d of %d views (%s)",
                arm,
                v.n_used,
                v.n_attempted,
                "; ".join(v.rejected) or "none rejected",
            )
            if v.n_used < min_views:
                raise CalibrationError(
                    f"{arm} arm: the board was usable in only {v.n_used} of {v.n_attempted} "
                    f"{ARM_SPECS[arm].wrist_camera} views (need ≥ {min_views}): "
                    + "; ".join(v.rejected)
                )
            views[arm] = v
    finally:
        mujoco.mj_setState(model, data, saved, spec)
        mujoco.mj_forward(model, data)
    return calibrate_from_views(views, method, refine=refine)
