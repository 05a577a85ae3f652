"""The calibration entry point, `calibrate_from_views`, on synthetic noisy board views."""

import numpy as np
import pytest
from calibration_scenes import observe_views, scenario

from lerobot_daiss.control.calibration import ARMS, CalibrationError, calibrate_from_views
from lerobot_daiss.geometry import rotation_error, translation_error


@pytest.mark.parametrize("refine", [False, True])
@pytest.mark.parametrize("seed", [0, 1])
def test_calibrate_from_views_recovers_the_base_to_base_transform(seed, refine):
    rng, fr3_T_panda, cameras, boards = scenario(seed)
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


@pytest.mark.parametrize("refine", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_calibrate_from_views_recovers_random_work_cells_despite_kinematics_noise(seed, refine):
    rng, fr3_T_panda, cameras, boards = scenario(seed, random_cell=True)
    views = {arm: observe_views(rng, boards[arm], cameras[arm], 15, fk_noise=True) for arm in ARMS}
    result = calibrate_from_views(views, refine=refine)
    assert translation_error(result.fr3_T_panda, fr3_T_panda) <= 1e-3
    assert np.rad2deg(rotation_error(result.fr3_T_panda, fr3_T_panda)) <= 0.2
    for arm in ARMS:
        assert translation_error(result.flange_T_camera[arm], cameras[arm]) <= 2e-3


def test_a_board_that_moved_during_the_views_is_reported():
    rng, _, cameras, boards = scenario(3)
    views = {
        "probe": observe_views(rng, boards["probe"], cameras["probe"], 12),
        "needle": observe_views(rng, boards["needle"], cameras["needle"], 12, moved_after=6),
    }
    with pytest.raises(CalibrationError, match="needle arm: the board's pose"):
        calibrate_from_views(views)
    with pytest.raises(ValueError, match="exactly the arms"):
        calibrate_from_views({"probe": views["probe"]})
