"""Hand-eye calibration, its joint refinement and the chain of eq. (3), without noise."""

import numpy as np
import pytest
from calibration_scenes import ORIENTED, K, observe_views, project, random_transform, scenario
from scipy.spatial.transform import Rotation

from lerobot_daiss.control.calibration import (
    base_to_base_transform,
    hand_eye_calibration,
    refine_hand_eye,
)
from lerobot_daiss.geometry import (
    invert_transform,
    make_transform,
    rotation_error,
    translation_error,
)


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


def test_refinement_converges_to_the_exact_solution_without_noise():
    rng, _, cameras, boards = scenario(2)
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
