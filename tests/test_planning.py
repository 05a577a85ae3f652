import numpy as np
import pytest

from lerobot_daiss.geometry import Pose
from lerobot_daiss.perception import TARGET_NOT_VISIBLE, TargetDetection
from lerobot_daiss.planning import NeedlePlanner, PlannerConfig

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # probe x = world x, probe z (beam) = world -z
SURFACE = 0.1
PRIOR = np.array([0.505, 0.004, 0.07])


def detection(lateral, depth, radius=0.003, confidence=0.9):
    return TargetDetection(True, confidence, (0.0, 0.0), (lateral, depth), radius)


def test_plan_carries_the_prior_until_the_target_is_seen():
    planner = NeedlePlanner(PRIOR, SURFACE)
    plan = planner.observe(Pose(np.array([0.5, 0.0, 0.12]), DOWN), False, TARGET_NOT_VISIBLE)
    np.testing.assert_array_equal(plan.target, PRIOR)
    assert not plan.refined
    plan = planner.observe(Pose(np.array([0.5, 0.0, SURFACE]), DOWN), True, TARGET_NOT_VISIBLE)
    np.testing.assert_array_equal(plan.target, PRIOR)


def test_image_sighting_refines_the_target_through_the_probe_pose():
    planner = NeedlePlanner(PRIOR, SURFACE)
    probe = Pose(np.array([0.5, 0.0, SURFACE]), DOWN)
    plan = planner.observe(probe, True, detection(0.002, 0.03))
    # lateral +2 mm along probe x = world x; 30 mm deep along the beam = world -z.
    np.testing.assert_allclose(plan.target, [0.502, 0.0, SURFACE - 0.03], atol=1e-12)
    assert plan.refined
    # Low-confidence detections are ignored.
    planner.observe(probe, True, detection(0.02, 0.05, confidence=0.2))
    np.testing.assert_allclose(planner.target, [0.502, 0.0, SURFACE - 0.03], atol=1e-12)


def test_off_centre_cuts_with_smaller_cross_sections_are_discounted():
    planner = NeedlePlanner(PRIOR, SURFACE)
    probe = Pose(np.array([0.5, 0.0, SURFACE]), DOWN)
    planner.observe(probe, True, detection(0.0, 0.030, radius=0.004))
    planner.observe(probe, True, detection(0.0, 0.031, radius=0.0039))
    planner.observe(probe, True, detection(0.005, 0.034, radius=0.0015))  # grazing cut
    np.testing.assert_allclose(planner.target, [0.5, 0.0, SURFACE - 0.0305], atol=1e-12)


@pytest.mark.parametrize("depth", [0.015, 0.03, 0.05])
def test_entry_is_in_plane_on_the_surface_at_30_to_60_degrees_clear_of_the_probe(depth):
    planner = NeedlePlanner(PRIOR, SURFACE)
    probe = Pose(np.array([0.5, 0.0, SURFACE]), DOWN)
    plan = planner.observe(probe, True, detection(0.0, depth))
    assert plan.entry[2] == pytest.approx(SURFACE)
    assert plan.entry[1] == pytest.approx(plan.target[1])  # in the imaging plane (x–z)
    assert np.deg2rad(30) - 1e-9 <= plan.insertion_angle <= np.deg2rad(60) + 1e-9
    assert plan.entry[0] - probe.position[0] >= 0.025  # on the +x side, clear of the array
    np.testing.assert_allclose(plan.as_vector(), np.concatenate((plan.entry, plan.target)))


def test_needle_side_mirrors_the_entry():
    planner = NeedlePlanner(PRIOR, SURFACE, PlannerConfig(needle_side=-1.0))
    plan = planner.observe(Pose(np.array([0.5, 0.0, SURFACE]), DOWN), True, detection(0.0, 0.03))
    assert plan.entry[0] < plan.target[0]


def test_bad_inputs_are_rejected():
    with pytest.raises(ValueError, match="prior_target"):
        NeedlePlanner([np.nan, 0.0, 0.0], SURFACE)
    with pytest.raises(ValueError, match="insertion angles"):
        PlannerConfig(min_insertion_angle=np.deg2rad(70))
    with pytest.raises(ValueError, match="needle_side"):
        PlannerConfig(needle_side=0.5)
