"""FrankaArmConfig: validation naming the field, the flange-to-tip forms, draccus round trip."""

from __future__ import annotations

import math

import draccus
import numpy as np
import pytest

from lerobot_daiss.geometry import make_transform, quaternion
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig

pytestmark = pytest.mark.timeout(10)

TURN_Z_30 = [math.cos(math.radians(15)), 0.0, 0.0, math.sin(math.radians(15))]


def test_defaults_are_valid_and_the_tip_is_the_flange():
    config = FrankaArmConfig(ip="172.16.0.2")
    assert config.model == "fr3" and config.realtime
    np.testing.assert_array_equal(config.flange_to_tip_transform(), np.eye(4))


def test_flange_to_tip_as_pose_matrix_or_nested_matrix_agree():
    expected = make_transform(quaternion.to_matrix(TURN_Z_30), [0.01, 0.0, 0.2])
    as_pose = FrankaArmConfig(ip="172.16.0.2", flange_to_tip=[0.01, 0.0, 0.2, *TURN_Z_30])
    as_flat = FrankaArmConfig(ip="172.16.0.2", flange_to_tip=expected.ravel().tolist())
    as_nested = FrankaArmConfig(ip="172.16.0.2", flange_to_tip=expected.tolist())
    for config in (as_pose, as_flat, as_nested):
        np.testing.assert_allclose(config.flange_to_tip_transform(), expected, atol=1e-12)
    assert len(as_nested.flange_to_tip) == 16  # flattened, so draccus can save it


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("ip", ""),
        ("ip", "172.16.0.2 "),
        ("model", "ur5"),
        ("flange_to_tip", [0.0, 0.0, 0.1]),
        ("flange_to_tip", [0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0]),
        ("flange_to_tip", (2 * np.eye(4)).ravel().tolist()),
        ("flange_to_tip", [0.0, 0.0, float("nan"), 1.0, 0.0, 0.0, 0.0]),
        ("dynamics_factor", 0.0),
        ("dynamics_factor", 1.5),
        ("translational_stiffness", 5000.0),
        ("rotational_stiffness", 0.5),
        ("max_position_error", 0.0),
        ("max_rotation_error", float("inf")),
        ("collision_torque_threshold", -1.0),
        ("collision_force_threshold", True),
        ("connect_timeout", 0.0),
    ],
)
def test_bad_values_raise_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        FrankaArmConfig(**{"ip": "172.16.0.2", field: value})


def test_draccus_round_trip_and_command_line():
    config = FrankaArmConfig(
        ip="172.16.0.3", model="panda", realtime=False, flange_to_tip=[0, 0, 0.2, *TURN_Z_30]
    )
    assert draccus.decode(FrankaArmConfig, draccus.encode(config)) == config

    parsed = draccus.parse(
        FrankaArmConfig,
        args=[
            "--ip=127.0.0.2",
            "--model=fr3",
            "--realtime=false",
            "--flange_to_tip=[0,0,0.1,1,0,0,0]",
        ],
    )
    assert parsed.ip == "127.0.0.2" and not parsed.realtime
    assert parsed.flange_to_tip_transform()[2, 3] == pytest.approx(0.1)
