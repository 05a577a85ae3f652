"""Calibration chain on synthetic, noisy board observations.

Noise model (stated): chessboard corners detected with 0.3 px (1σ) Gaussian pixel noise
on a 640×480 camera (f = 600 px); arm forward kinematics 0.05 mm / 0.01° (1σ) noise;
15 views per arm at 0.25–0.45 m from a 7×5 board of 30 mm squares.
"""

import json

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_daiss.control import (
    ChessboardTarget,
    base_to_base_transform,
    calibrate_base_to_base,
    estimate_board_pose,
    hand_eye_calibration,
)
from lerobot_daiss.control.calibration import (
    ARMS,
    BaseToBaseCalibration,
    BoardObservation,
    BoardViews,
    CalibrationError,
    calibrate_from_views,
    refine_hand_eye,
    reprojection_rms,
)
from lerobot_daiss.geometry import (
    check_rigid_transform,
    invert_transform,
    make_transform,
    rotation_error,
    translation_error,
)

K = np.array([[600.0, 0.0, 320.0], [0.0, 600.0, 240.0], [0.0, 0.0, 1.0]])
BOARD = ChessboardTarget(inner_corners=(7, 5), square_size=0.03)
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


def observe(rng, base_T_board, flange_T_camera, n_views):
    """Noisy (base_T_flange, camera_T_board) pairs for views around the board."""
    centre = base_T_board[:3, 3] + base_T_board[:3, :3] @ BOARD.object_points.mean(axis=0)
    normal = base_T_board[:3, :3] @ np.array([0.0, 0.0, -1.0])  # cameras look at the face
    flanges, boards = [], []
    while len(flanges) < n_views:
        direction = normal + 0.6 * rng.standard_normal(3)
        direction /= np.linalg.norm(direction)
        cam = look_at(centre + rng.uniform(0.25, 0.45) * direction, centre)
        roll = make_transform(
            Rotation.from_rotvec([0, 0, rng.uniform(-0.6, 0.6)]).as_matrix(), np.zeros(3)
        )
        base_T_camera = cam @ roll
        camera_T_board = invert_transform(base_T_camera) @ base_T_board
        pts_cam = BOARD.object_points @ camera_T_board[:3, :3].T + camera_T_board[:3, 3]
        if np.any(pts_cam[:, 2] < 0.1):
            continue
        pixels = pts_cam @ K.T
        pixels = pixels[:, :2] / pixels[:, 2:] + PIXEL_NOISE * rng.standard_normal(
            (len(pts_cam), 2)
        )
        if np.any(pixels < 0) or np.any(pixels[:, 0] > 640) or np.any(pixels[:, 1] > 480):
            continue
        base_T_flange = base_T_camera @ invert_transform(flange_T_camera)
        noise = make_transform(
            Rotation.from_rotvec(FK_NOISE_RAD * rng.standard_normal(3)).as_matrix(),
            FK_NOISE_M * rng.standard_normal(3),
        )
        flanges.append(base_T_flange @ noise)
        boards.append(estimate_board_pose(BOARD.object_points, pixels, K))
    return flanges, boards


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_chain_recovers_the_base_to_base_transform_from_noisy_views(seed):
    rng = np.random.default_rng(seed)
    fr3_T_panda = make_transform(
        Rotation.from_euler("z", np.pi + rng.uniform(-0.3, 0.3)).as_matrix(),
        [1.0 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(-0.02, 0.02)],
    )
    fr3_T_board = make_transform(
        Rotation.from_euler("xz", [np.pi, 0.2]).as_matrix(), [0.5, -0.1, 0.02]
    )
    panda_T_board = invert_transform(fr3_T_panda) @ fr3_T_board
    fr3_e_T_c = make_transform(
        Rotation.from_euler("xyz", [0.05, -0.1, 1.6]).as_matrix(), [0.05, -0.02, 0.04]
    )
    panda_e_T_c = make_transform(
        Rotation.from_euler("xyz", [-0.1, 0.05, -1.5]).as_matrix(), [0.06, 0.03, 0.05]
    )

    fr3_views = observe(rng, fr3_T_board, fr3_e_T_c, 15)
    panda_views = observe(rng, panda_T_board, panda_e_T_c, 15)
    estimate, fr3_e_T_c_est, panda_e_T_c_est = calibrate_base_to_base(*fr3_views, *panda_views)

    check_rigid_transform(estimate)
    assert translation_error(estimate, fr3_T_panda) <= 1e-3
    assert np.rad2deg(rotation_error(estimate, fr3_T_panda)) <= 0.2
    assert translation_error(fr3_e_T_c_est, fr3_e_T_c) <= 2e-3
    assert translation_error(panda_e_T_c_est, panda_e_T_c) <= 2e-3


def test_eq3_is_exact_without_noise():
    rng = np.random.default_rng(3)
    fr3_b_T_e, fr3_e_T_c, panda_b_T_e, panda_e_T_c = (random_transform(rng, 0.5) for _ in range(4))
    fr3_T_panda = random_transform(rng, 1.0)
    fr3_T_board = random_transform(rng, 0.5)
    fr3_c_T_m = invert_transform(fr3_b_T_e @ fr3_e_T_c) @ fr3_T_board
    panda_c_T_m = (
        invert_transform(panda_b_T_e @ panda_e_T_c) @ invert_transform(fr3_T_panda) @ fr3_T_board
    )
    out = base_to_base_transform(
        fr3_b_T_e, fr3_e_T_c, fr3_c_T_m, panda_c_T_m, panda_e_T_c, panda_b_T_e
    )
    np.testing.assert_allclose(out, fr3_T_panda, atol=1e-12)


def test_hand_eye_recovers_a_known_camera_mount_without_noise():
    rng = np.random.default_rng(4)
    e_T_c = random_transform(rng, 0.05)
    b_T_m = random_transform(rng, 0.5)
    flanges = [random_transform(rng, 0.5) for _ in range(8)]
    boards = [invert_transform(b @ e_T_c) @ b_T_m for b in flanges]
    for method in ("horaud", "tsai", "park"):
        est = hand_eye_calibration(flanges, boards, method=method)
        assert translation_error(est, e_T_c) < 1e-6
        assert rotation_error(est, e_T_c) < 1e-6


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


def test_bad_inputs_are_rejected():
    good = np.eye(4)
    not_rigid = np.eye(4)
    not_rigid[0, 0] = 2.0
    with pytest.raises(ValueError, match="proper rotation"):
        base_to_base_transform(not_rigid, good, good, good, good, good)
    with pytest.raises(ValueError, match="4×4"):
        base_to_base_transform(np.eye(3), good, good, good, good, good)
    with pytest.raises(ValueError, match="at least 3"):
        hand_eye_calibration([good, good], [good, good])
    with pytest.raises(ValueError, match="paired"):
        hand_eye_calibration([good] * 3, [good] * 4)
    with pytest.raises(ValueError, match="unknown hand-eye method"):
        hand_eye_calibration([good] * 3, [good] * 3, method="magic")


# -- board orientation, joint refinement, the calibration from views -------------------

ORIENTED = ChessboardTarget(inner_corners=(8, 5), square_size=0.03)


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


def project(target, camera_T_board):
    pts = target.object_points @ camera_T_board[:3, :3].T + camera_T_board[:3, 3]
    pixels = pts @ K.T
    return pixels[:, :2] / pixels[:, 2:]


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


def observe_views(rng, base_T_board, flange_T_camera, n_views, moved_after=None):
    """BoardViews of noisy corner pixels; the board jumps 2 cm after ``moved_after`` views."""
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


def _scenario(seed):
    rng = np.random.default_rng(seed)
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


@pytest.mark.parametrize("refine", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_calibrate_from_views_recovers_the_base_to_base_transform(seed, refine):
    rng, fr3_T_panda, cameras, boards = _scenario(seed)
    views = {arm: observe_views(rng, boards[arm], cameras[arm], 15) for arm in ARMS}
    result = calibrate_from_views(views, refine=refine)
    assert translation_error(result.fr3_T_panda, fr3_T_panda) <= 1e-3
    assert np.rad2deg(rotation_error(result.fr3_T_panda, fr3_T_panda)) <= 0.2
    for arm in ARMS:
        assert translation_error(result.flange_T_camera[arm], cameras[arm]) <= 2e-3
        # The joint fit leaves the injected noise: sqrt(2) x 0.3 px per corner.
        rms = result.residuals[f"{arm}.reprojection_rms_px"]
        assert 0.3 < rms < 0.55
        assert result.residuals[f"{arm}.board_spread_mm"] < 1.0
    assert result.n_views == {"probe": 15, "needle": 15}


def test_refinement_converges_to_the_exact_solution_without_noise():
    rng, _, cameras, boards = _scenario(2)
    views = observe_views(rng, boards["needle"], cameras["needle"], 8)
    exact = [
        invert_transform(b @ cameras["needle"]) @ boards["needle"] for b in views.base_T_flange
    ]
    pixels = np.stack([project(ORIENTED, c) for c in exact])
    start_camera = cameras["needle"] @ make_transform(
        Rotation.from_rotvec([0.01, -0.02, 0.015]).as_matrix(), [0.004, -0.003, 0.005]
    )
    start_board = boards["needle"] @ make_transform(
        Rotation.from_rotvec([-0.01, 0.0, 0.02]).as_matrix(), [0.005, 0.002, -0.004]
    )
    e_T_c, b_T_m, rms = refine_hand_eye(
        views.base_T_flange, pixels, ORIENTED.object_points, K, start_camera, start_board
    )
    assert translation_error(e_T_c, cameras["needle"]) < 1e-6
    assert rotation_error(e_T_c, cameras["needle"]) < 1e-6
    assert translation_error(b_T_m, boards["needle"]) < 1e-6
    assert rms < 1e-4


def test_a_board_that_moved_during_the_views_is_reported():
    rng, _, cameras, boards = _scenario(3)
    views = {
        "probe": observe_views(rng, boards["probe"], cameras["probe"], 12),
        "needle": observe_views(rng, boards["needle"], cameras["needle"], 12, moved_after=6),
    }
    with pytest.raises(CalibrationError, match="needle arm: the board's pose"):
        calibrate_from_views(views)
    with pytest.raises(ValueError, match="exactly the arms"):
        calibrate_from_views({"probe": views["probe"]})


# -- the persisted calibration ----------------------------------------------------------


def make_calibration():
    rng = np.random.default_rng(5)
    return BaseToBaseCalibration(
        fr3_T_panda=make_transform(Rotation.from_euler("z", -2.44).as_matrix(), [1.0, 0.4, 0.0]),
        flange_T_camera={arm: random_transform(rng, 0.05) for arm in ARMS},
        method="horaud",
        n_views={"probe": 12, "needle": 11},
        residuals={"probe.reprojection_rms_px": 0.054, "needle.board_spread_mm": 0.04},
    )


def test_calibration_file_round_trip_is_exact(tmp_path):
    calibration = make_calibration()
    path = tmp_path / "robots" / "daiss_follower" / "main.json"  # parents do not exist yet
    assert calibration.save(path) == path
    assert sorted(p.name for p in path.parent.iterdir()) == ["main.json"]  # no temp file left
    loaded = BaseToBaseCalibration.load(path)
    np.testing.assert_array_equal(loaded.fr3_T_panda, calibration.fr3_T_panda)
    for arm in ARMS:
        np.testing.assert_array_equal(loaded.flange_T_camera[arm], calibration.flange_T_camera[arm])
    assert loaded.to_dict() == calibration.to_dict()
    assert loaded.timestamp == calibration.timestamp
    assert "t=(1.0000, 0.4000, 0.0000) m" in loaded.summary()
    # Saving again replaces the file.
    BaseToBaseCalibration(**{**vars(calibration), "method": "tsai"}).save(path)
    assert BaseToBaseCalibration.load(path).method == "tsai"


def _set(keys, value):
    def mutate(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value

    return mutate


def _delete(*keys):
    def mutate(data):
        target = data
        for key in keys[:-1]:
            target = target[key]
        del target[keys[-1]]

    return mutate


def _scale_rotation(data):
    data["fr3_T_panda"][0][:3] = [1.01 * v for v in data["fr3_T_panda"][0][:3]]


CORRUPTIONS = {
    "truncated JSON": (lambda text: text[: len(text) // 2], "not valid JSON"),
    "empty file": (lambda text: "", "not valid JSON"),
    "binary garbage": (lambda text: b"\xff\xfe\x00garbage", "not valid JSON"),
    "not an object": (lambda text: "[1, 2, 3]", "expected a JSON object"),
    "missing key": (_delete("fr3_T_panda"), "missing keys ['fr3_T_panda']"),
    "wrong shape": (_set(["fr3_T_panda"], np.eye(3).tolist()), "4×4"),
    "ragged matrix": (_set(["fr3_T_panda", 1], [1.0, 2.0]), "not a numeric matrix"),
    "text in matrix": (_set(["fr3_T_panda", 0, 0], "one"), "not a numeric matrix"),
    "not rigid": (_scale_rotation, "proper rotation"),
    "bad bottom row": (_set(["fr3_T_panda", 3], [0.0, 0.0, 1.0, 1.0]), "bottom row"),
    "NaN": (_set(["fr3_T_panda", 0, 3], float("nan")), "non-finite"),
    "infinity": (_set(["flange_T_camera", "probe", 1, 3], float("inf")), "non-finite"),
    "bases 10 m apart": (_set(["fr3_T_panda", 0, 3], 10.0), "implausibly far"),
    "camera 2 m off the flange": (
        _set(["flange_T_camera", "needle", 2, 3], 2.0),
        "flange_T_camera['needle'] translation",
    ),
    "missing arm": (_delete("flange_T_camera", "needle"), "exactly the arms"),
    "unknown method": (_set(["method"], "magic"), "unknown hand-eye method"),
    "method not a string": (_set(["method"], ["horaud"]), "unknown hand-eye method"),
    "views not per arm": (_set(["n_views"], [12, 12]), "n_views must have exactly the arms"),
    "too few views": (_set(["n_views", "probe"], 2), "n_views['probe']"),
    "negative residual": (_set(["residuals", "probe.reprojection_rms_px"], -1.0), "≥ 0"),
    "bad timestamp": (_set(["timestamp"], "yesterday"), "not ISO 8601"),
    "future format": (_set(["format_version"], 2), "format_version"),
}


@pytest.mark.parametrize("case", list(CORRUPTIONS), ids=list(CORRUPTIONS))
def test_a_corrupted_calibration_file_is_rejected_naming_the_file(tmp_path, case):
    corrupt, reason = CORRUPTIONS[case]
    path = make_calibration().save(tmp_path / "main.json")
    text = path.read_text()
    if corrupt.__code__.co_varnames[:1] == ("text",):
        text = corrupt(text)
    else:
        data = json.loads(text)
        corrupt(data)
        text = json.dumps(data)
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text)
    with pytest.raises(ValueError) as info:
        BaseToBaseCalibration.load(path)
    message = str(info.value)
    assert str(path) in message
    assert reason in message


def test_a_missing_calibration_file_is_a_file_not_found_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        BaseToBaseCalibration.load(tmp_path / "absent.json")


def test_an_invalid_calibration_cannot_be_made_or_saved(tmp_path):
    good = vars(make_calibration())
    with pytest.raises(ValueError, match="4×4"):
        BaseToBaseCalibration(**{**good, "fr3_T_panda": np.eye(3)})
    with pytest.raises(ValueError, match="non-finite"):
        BaseToBaseCalibration(**{**good, "fr3_T_panda": np.full((4, 4), np.nan)})
    assert not (tmp_path / "x.json").exists()
