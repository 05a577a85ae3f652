"""Calibration in simulation: the calibration board in the scene, the wrist cameras'
intrinsics and mounts, and the full hand-eye + base-to-base run recovering the scene's true
``fr3_T_panda`` from rendered images (≤ 1 mm, ≤ 0.2 deg), with clear errors for bad views.

Measured (``calibrate_in_sim``, 12 views per arm, 480×640): with jittered viewpoints (seeds
0-9) fr3_T_panda within 0.07-0.35 mm and 0.007-0.033 deg, flange_T_camera within 0.06 mm
and 0.03 deg; with the nominal viewpoints 0.42-0.46 mm and 0.040-0.044 deg.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_daiss.control.calibration import (
    ARMS,
    BaseToBaseCalibration,
    CalibrationError,
)
from lerobot_daiss.geometry import (
    invert_transform,
    pose_to_transform,
    rotation_error,
    translation_error,
)
from lerobot_daiss.sim.calibration_rig import (
    DEFAULT_N_VIEWS,
    calibrate_in_sim,
    collect_board_views,
    plan_views,
)
from lerobot_daiss.sim.scene import ARM_SPECS, CALIBRATION_BOARD, DaissScene

RUNS = ((0, 0), (1, 1), (2, 2), (3, None))
"""(scene seed, viewpoint jitter seed); None: the nominal viewpoints, as the Robot uses."""


@pytest.fixture(scope="module")
def scene():
    s = DaissScene()
    yield s
    s.close()


def snapshot(scene):
    d = scene.data
    return d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), float(d.time)


def assert_same_state(a, b):
    for x, y in zip(a[:3], b[:3], strict=True):
        np.testing.assert_array_equal(x, y)
    assert a[3] == b[3]


# -- the scene's calibration pieces -------------------------------------------------------


def test_the_mjcf_board_is_the_calibration_board(scene):
    m = scene.model
    body = m.body("board/board").id
    dark_material = m.material("board/board_dark").id
    geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == body]
    dark = [g for g in geoms if m.geom_matid[g] == dark_material]
    cols, rows = CALIBRATION_BOARD.inner_corners
    s = CALIBRATION_BOARD.square_size
    cells = np.rint(m.geom_pos[dark][:, :2] / s - 0.5).astype(int)  # lower corner (i, j)
    expected = {
        (i, j) for i in range(-1, cols) for j in range(-1, rows) if (i + j) % 2 == 0
    }  # the square between inner corners (0, 0) and (1, 1) is dark
    assert {tuple(c) for c in cells} == expected and len(dark) == len(expected)
    np.testing.assert_allclose(m.geom_pos[dark][:, :2], (cells + 0.5) * s, atol=1e-9)
    np.testing.assert_allclose(m.geom_size[dark][:, :2], s / 2, atol=1e-9)
    # The printed face is the board frame's z = 0 plane; the board lies in z > 0.
    np.testing.assert_allclose(m.geom_pos[dark][:, 2] - m.geom_size[dark][:, 2], 0, atol=1e-9)
    assert all(m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0 for g in geoms)
    # It lies face up on the table, away from the phantom.
    world_T_board = scene.world_T_board()
    np.testing.assert_allclose(world_T_board[:3, 2], [0, 0, -1], atol=1e-9)
    phantom = scene.world_T_phantom()[:3, 3]
    corners = CALIBRATION_BOARD.object_points @ world_T_board[:3, :3].T + world_T_board[:3, 3]
    assert np.all(corners[:, 1] < phantom[1] - 0.1)


def test_camera_intrinsics_follow_fovy(scene):
    k = scene.camera_intrinsics("probe_wrist", 480, 640)
    focal = 240 / np.tan(np.deg2rad(70) / 2)
    np.testing.assert_allclose(k, [[focal, 0, 319.5], [0, focal, 239.5], [0, 0, 1]])
    with pytest.raises(ValueError, match="unknown camera"):
        scene.camera_intrinsics("side", 480, 640)


@pytest.mark.parametrize("arm", ARMS)
def test_a_rendered_board_lies_where_intrinsics_and_poses_put_it(scene, arm):
    # One planned view; the detected corners must be where the scene's camera pose, the
    # intrinsics and the board frame project them (this pins the pixel and frame
    # conventions and the corner order).
    scene.reset(0)
    camera = ARM_SPECS[arm].wrist_camera
    views = collect_board_views(scene, arm, 3, seed=0)
    assert views.n_used == 3
    scene.reset(0)
    k = scene.camera_intrinsics(camera, 480, 640)
    for flange, observation in zip(views.base_T_flange, views.observations, strict=True):
        world_T_camera = scene.world_T_base(arm) @ flange @ scene.flange_T_camera(arm)
        camera_T_board = invert_transform(world_T_camera) @ scene.world_T_board()
        points = CALIBRATION_BOARD.object_points @ camera_T_board[:3, :3].T
        pixels = (points + camera_T_board[:3, 3]) @ k.T
        pixels = pixels[:, :2] / pixels[:, 2:]
        assert np.abs(observation.image_points - pixels).max() < 0.3
        assert translation_error(observation.camera_T_board, camera_T_board) < 1e-3


@pytest.mark.parametrize("arm", ARMS)
def test_flange_T_camera_is_a_rigid_mount_and_base_T_flange_follows_the_tool(scene, arm):
    scene.reset(0)
    mount = scene.flange_T_camera(arm)
    tool = invert_transform(scene.base_T_flange(arm)) @ pose_to_transform(*scene.tool_pose(arm))
    q = scene.joint_positions(arm) + np.array([0.2, -0.1, 0.15, 0.2, -0.3, 0.25, 0.4])
    scene.set_joint_positions(arm, q)
    np.testing.assert_allclose(scene.flange_T_camera(arm), mount, atol=1e-12)
    moved = invert_transform(scene.base_T_flange(arm)) @ pose_to_transform(*scene.tool_pose(arm))
    np.testing.assert_allclose(moved, tool, atol=1e-12)
    assert np.linalg.norm(mount[:3, 3]) < 0.2  # the camera is on the wrist
    scene.reset(0)


def test_antialiased_render_is_the_same_view_and_checks_the_buffer(scene):
    scene.reset(0)
    plain = scene.render("needle_wrist", 120, 160).astype(float)
    smooth = scene.render_antialiased("needle_wrist", 120, 160).astype(float)
    assert smooth.shape == plain.shape
    assert np.abs(smooth - plain).mean() < 5.0  # same scene, softer edges
    with pytest.raises(ValueError, match="offscreen buffer"):
        scene.render_antialiased("needle_wrist", 480, 640, supersample=3)


@pytest.mark.parametrize("arm", ARMS)
def test_planned_views_turn_the_camera_about_different_axes(scene, arm):
    scene.reset(0)
    targets = plan_views(scene, arm, DEFAULT_N_VIEWS, seed=0)
    rotations = Rotation.from_matrix(np.stack([t[:3, :3] for t in targets]))
    relative = rotations[1:] * rotations[0].inv()
    angles = np.rad2deg(relative.magnitude())
    assert angles.min() > 2 and angles.max() > 30
    axes = relative.as_rotvec() / np.deg2rad(angles)[:, None]
    assert np.linalg.svd(axes, compute_uv=False).min() > 0.3 * np.sqrt(len(axes))


# -- the full calibration -------------------------------------------------------------------


@pytest.fixture(scope="module", params=RUNS, ids=[f"scene{a}-views{b}" for a, b in RUNS])
def calibrated(request, scene):
    scene_seed, view_seed = request.param
    scene.reset(scene_seed)
    before = snapshot(scene)
    calibration = calibrate_in_sim(scene, seed=view_seed)
    truth = {
        "fr3_T_panda": scene.fr3_T_panda(),
        **{arm: scene.flange_T_camera(arm) for arm in ARMS},
    }
    return calibration, truth, before, snapshot(scene)


def test_sim_calibration_recovers_the_true_base_to_base_transform(calibrated):
    calibration, truth, _, _ = calibrated
    assert translation_error(calibration.fr3_T_panda, truth["fr3_T_panda"]) <= 1e-3
    assert np.rad2deg(rotation_error(calibration.fr3_T_panda, truth["fr3_T_panda"])) <= 0.2


def test_sim_calibration_recovers_the_camera_mounts(calibrated):
    calibration, truth, _, _ = calibrated
    for arm in ARMS:
        assert translation_error(calibration.flange_T_camera[arm], truth[arm]) <= 0.5e-3
        assert np.rad2deg(rotation_error(calibration.flange_T_camera[arm], truth[arm])) <= 0.1


def test_sim_calibration_reports_views_and_residuals(calibrated):
    calibration, _, _, _ = calibrated
    assert all(calibration.n_views[arm] >= 10 for arm in ARMS)
    for arm in ARMS:
        assert calibration.residuals[f"{arm}.reprojection_rms_px"] < 0.2
        assert calibration.residuals[f"{arm}.board_spread_mm"] < 0.5
        assert calibration.residuals[f"{arm}.board_spread_deg"] < 0.1


def test_sim_calibration_leaves_the_scene_as_it_found_it(calibrated):
    _, _, before, after = calibrated
    assert_same_state(before, after)


def test_sim_calibration_round_trips_through_its_file(calibrated, tmp_path):
    calibration, _, _, _ = calibrated
    path = calibration.save(tmp_path / "calibration" / "robots" / "daiss_follower" / "x.json")
    loaded = BaseToBaseCalibration.load(path)
    np.testing.assert_array_equal(loaded.fr3_T_panda, calibration.fr3_T_panda)
    for arm in ARMS:
        np.testing.assert_array_equal(loaded.flange_T_camera[arm], calibration.flange_T_camera[arm])
    assert loaded.to_dict() == calibration.to_dict()


# -- bad views ------------------------------------------------------------------------------


def test_too_few_views_are_refused(scene):
    with pytest.raises(ValueError, match="at least 3 views"):
        calibrate_in_sim(scene, n_views=2)
    with pytest.raises(ValueError, match="min_views"):
        calibrate_in_sim(scene, n_views=4, min_views=5)


def blank(views_to_spoil):
    """An image filter replacing the wrist images of the chosen (arm, view)s (view None:
    all of that arm's) by a featureless grey frame, as a dropped or corrupted frame."""

    def spoil(arm, view, image):
        if (arm, view) in views_to_spoil or (arm, None) in views_to_spoil:
            return np.full_like(image, 128)
        return image

    return spoil


def test_corrupted_board_images_give_a_clear_error_and_keep_the_scene(scene):
    scene.reset(1)
    before = snapshot(scene)
    with pytest.raises(CalibrationError) as info:
        calibrate_in_sim(scene, n_views=4, image_filter=blank({("needle", None)}))
    message = str(info.value)
    assert "needle arm" in message and "0 of 4 needle_wrist views" in message
    assert "view 0: board not found" in message
    assert_same_state(before, snapshot(scene))


def test_too_few_usable_views_give_a_clear_error(scene):
    scene.reset(1)
    spoiled = blank({("probe", 1), ("probe", 3)})
    with pytest.raises(CalibrationError, match=r"probe arm: .* only 2 of 4 .*need ≥ 3"):
        calibrate_in_sim(scene, n_views=4, image_filter=spoiled)


def test_views_that_fit_badly_are_dropped_with_the_reason(scene):
    scene.reset(1)
    with pytest.raises(CalibrationError, match=r"view 0: reprojection RMS 0\.\d+ px > 0\.001"):
        calibrate_in_sim(scene, n_views=3, max_rms_px=1e-3)


def test_the_state_is_restored_even_when_a_view_raises(scene):
    scene.reset(2)
    before = snapshot(scene)

    def explode(arm, view, image):
        raise RuntimeError("camera unplugged")

    with pytest.raises(RuntimeError, match="unplugged"):
        calibrate_in_sim(scene, n_views=3, image_filter=explode)
    assert_same_state(before, snapshot(scene))
