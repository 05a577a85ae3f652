import numpy as np
import pytest

from lerobot_daiss.control import NotEngagedError, ReferenceMapping
from lerobot_daiss.geometry import Pose, quaternion

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def rot_z(angle):
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


def random_pose(rng, scale=0.3):
    return Pose(
        scale * rng.standard_normal(3), quaternion.as_unit_quaternion(rng.standard_normal(4))
    )


def test_engagement_maps_leader_reference_to_follower_reference():
    rng = np.random.default_rng(1)
    leader0, follower0 = random_pose(rng), random_pose(rng)
    mapping = ReferenceMapping()
    mapping.engage(leader0, follower0)
    out = mapping.target(leader0)
    np.testing.assert_allclose(out.position, follower0.position, atol=1e-15)
    assert quaternion.angle_between(out.quat, follower0.quat) < 1e-7


def test_absolute_rule_p_plus_dp_and_dR_times_R0():
    leader0 = Pose(np.array([0.1, 0.2, 0.3]), rot_z(0.3))
    follower0 = Pose(np.array([0.5, 0.0, 0.4]), np.array([0.0, 1.0, 0.0, 0.0]))
    mapping = ReferenceMapping()
    mapping.engage(leader0, follower0)
    leader = Pose(
        leader0.position + [0.01, -0.02, 0.03], quaternion.multiply(rot_z(0.2), leader0.quat)
    )
    out = mapping.target(leader)
    np.testing.assert_allclose(out.position, [0.51, -0.02, 0.43], atol=1e-15)
    expected_rot = quaternion.to_matrix(rot_z(0.2)) @ quaternion.to_matrix(follower0.quat)
    np.testing.assert_allclose(quaternion.to_matrix(out.quat), expected_rot, atol=1e-12)


def test_tracker_to_base_rotation_and_scale_apply_to_the_displacement():
    a = quaternion.to_matrix(rot_z(np.pi / 2))  # tracker x → base y
    mapping = ReferenceMapping(tracker_to_base=a, scale=0.5)
    mapping.engage(Pose(np.zeros(3), IDENTITY), Pose(np.zeros(3), IDENTITY))
    # A leader rotation about the tracker x axis is a follower rotation about base y.
    about_x = np.array([np.cos(0.1), np.sin(0.1), 0.0, 0.0])
    out = mapping.target(Pose(np.array([0.02, 0.0, 0.0]), about_x))
    np.testing.assert_allclose(out.position, [0.0, 0.01, 0.0], atol=1e-15)
    np.testing.assert_allclose(out.quat, [np.cos(0.1), 0.0, np.sin(0.1), 0.0], atol=1e-12)


def test_no_drift_after_100k_small_motions_that_return_to_start():
    rng = np.random.default_rng(7)
    leader0, follower0 = random_pose(rng), random_pose(rng)
    mapping = ReferenceMapping()
    mapping.engage(leader0, follower0)
    n = 100_000
    dp = 1e-4 * rng.standard_normal((n, 3))
    dq = quaternion.as_unit_quaternion(
        np.column_stack((np.ones(n), 1e-3 * rng.standard_normal((n, 3))))
    )
    p, q = leader0.position.copy(), leader0.quat.copy()
    path = []
    for i in range(n):  # the walk out …
        p, q = p + dp[i], quaternion.multiply(dq[i], q)
        path.append((p, q))
    for i in reversed(range(n)):  # … and back, by undoing each motion
        p, q = p - dp[i], quaternion.multiply(quaternion.conjugate(dq[i]), q)
    for k in range(0, n, 997):  # the mapping is evaluated along the way
        mapping.target(Pose(*path[k]))
    out = mapping.target(Pose(p, q))
    assert np.linalg.norm(out.position - follower0.position) < 1e-9
    assert quaternion.angle_between(out.quat, follower0.quat) < 1e-6


def test_clutch_re_engagement_does_not_jump():
    mapping = ReferenceMapping()
    mapping.engage(Pose(np.zeros(3), IDENTITY), Pose(np.array([0.5, 0.0, 0.3]), IDENTITY))
    held = mapping.target(Pose(np.array([0.05, 0.0, 0.0]), rot_z(0.4)))
    # The operator lifts the tool away (clutch open), moves, and re-engages there.
    moved_leader = Pose(np.array([-0.2, 0.3, 0.1]), rot_z(-1.0))
    mapping.engage(moved_leader, held)
    after = mapping.target(moved_leader)
    np.testing.assert_allclose(after.position, held.position, atol=1e-15)
    assert quaternion.angle_between(after.quat, held.quat) < 1e-7
    # … and motion continues from there.
    nudged = mapping.target(Pose(moved_leader.position + [0.0, 0.0, 0.01], moved_leader.quat))
    np.testing.assert_allclose(nudged.position, held.position + [0.0, 0.0, 0.01], atol=1e-15)


def test_unengaged_mapping_raises():
    with pytest.raises(NotEngagedError, match="engage"):
        ReferenceMapping().target(Pose(np.zeros(3), IDENTITY))
    mapping = ReferenceMapping()
    mapping.engage(Pose(np.zeros(3), IDENTITY), Pose(np.zeros(3), IDENTITY))
    mapping.disengage()
    assert not mapping.engaged
    with pytest.raises(NotEngagedError):
        mapping.target(Pose(np.zeros(3), IDENTITY))


@pytest.mark.parametrize(
    ("position", "quat", "message"),
    [
        ([np.nan, 0.0, 0.0], IDENTITY, "leader.position"),
        ([0.0, np.inf, 0.0], IDENTITY, "leader.position"),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], "leader.quat"),
    ],
)
def test_bad_leader_pose_raises_naming_it(position, quat, message):
    mapping = ReferenceMapping()
    mapping.engage(Pose(np.zeros(3), IDENTITY), Pose(np.zeros(3), IDENTITY))
    with pytest.raises(ValueError, match=message):
        mapping.target(Pose(np.array(position), np.array(quat)))


def test_bad_configuration_is_rejected():
    with pytest.raises(ValueError, match="rotation"):
        ReferenceMapping(tracker_to_base=np.diag([1.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="scale"):
        ReferenceMapping(scale=0.0)


def test_leader_for_inverts_target():
    rng = np.random.default_rng(4)
    rot = quaternion.to_matrix(random_pose(rng).quat)
    mapping = ReferenceMapping(rot, scale=0.5)
    with pytest.raises(NotEngagedError):
        mapping.leader_for(Pose(np.zeros(3), np.array([1.0, 0, 0, 0])))
    mapping.engage(random_pose(rng), random_pose(rng))
    for _ in range(20):
        leader = random_pose(rng)
        back = mapping.leader_for(mapping.target(leader))
        np.testing.assert_allclose(back.position, leader.position, atol=1e-12)
        assert abs(abs(back.quat @ leader.quat) - 1.0) < 1e-12
