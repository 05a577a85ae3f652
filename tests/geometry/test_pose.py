"""Pose: validation, the 7-field vector form, and expressing a pose in another frame."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_daiss.geometry import (
    Pose,
    invert_transform,
    make_transform,
    pose_to_transform,
    quaternion,
)


def test_in_frame_of_a_base_turned_half_way_round_and_shifted():
    """The Panda base 1 m along the FR3's x, turned 180° about z to face it: a needle tip
    0.2 m in front of the Panda, pointing down, is 0.8 m in front of the FR3, still
    pointing down but turned about z with its base."""
    fr3_T_panda = make_transform(np.diag([-1.0, -1.0, 1.0]), [1.0, 0.0, 0.0])
    down = np.array([0.0, 1.0, 0.0, 0.0])  # 180° about x: tool z along −z
    needle = Pose(np.array([0.2, 0.1, 0.3]), down)
    seen = needle.in_frame(fr3_T_panda)
    np.testing.assert_allclose(seen.position, [0.8, -0.1, 0.3], atol=1e-15)
    # (180° about z) ⊗ (180° about x) = 180° about y.
    assert quaternion.angle_between(seen.quat, [0.0, 0.0, 1.0, 0.0]) < 1e-7


@pytest.mark.parametrize("seed", range(5))
def test_in_frame_composes_like_the_transforms(seed):
    rng = np.random.default_rng(seed)
    a_T_b = make_transform(Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3))
    pose = Pose.checked(rng.normal(size=3), rng.normal(size=4))
    seen = pose.in_frame(a_T_b)
    np.testing.assert_allclose(
        pose_to_transform(*seen), a_T_b @ pose_to_transform(*pose), atol=1e-12
    )
    assert seen.quat[0] >= 0.0  # one sign for the same rotation, as from_matrix gives
    back = seen.in_frame(invert_transform(a_T_b))
    np.testing.assert_allclose(back.position, pose.position, atol=1e-12)
    assert quaternion.angle_between(back.quat, pose.quat) < 1e-7


@pytest.mark.parametrize("magnitude", [1e-5, 1e100, 1e200, 1e300])
def test_checked_and_from_vector_normalise_any_finite_magnitude(magnitude):
    q = quaternion.as_unit_quaternion([0.3, -0.5, 0.1, 0.8])
    for pose in (
        Pose.checked([0.1, 0.2, 0.3], magnitude * q),
        Pose.from_vector([0.1, 0.2, 0.3, *(magnitude * q)]),
    ):
        np.testing.assert_allclose(pose.quat, q, atol=1e-15)


@pytest.mark.parametrize("magnitude", [0.0, 1e-200, 1e-12])
def test_checked_refuses_a_quaternion_too_short_for_an_orientation(magnitude):
    with pytest.raises(ValueError, match=r"probe\.quat has (zero )?length"):
        Pose.checked([0.1, 0.2, 0.3], magnitude * np.array([0.3, -0.5, 0.1, 0.8]), "probe")
