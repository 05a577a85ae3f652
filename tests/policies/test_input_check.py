"""A checkpoint is refused, with the mismatch named, when its inputs are not what feeds it."""

from __future__ import annotations

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import OBS_STATE

from lerobot_daiss.policies.input_check import FeatureMismatchError, check_inputs, input_mismatches

ULTRASOUND = "observation.images.ultrasound"
OVERHEAD = "observation.images.overhead"
REQUIRED = {
    OBS_STATE: PolicyFeature(FeatureType.STATE, (4,)),
    ULTRASOUND: PolicyFeature(FeatureType.VISUAL, (3, 64, 64)),
    OVERHEAD: PolicyFeature(FeatureType.VISUAL, (3, 48, 64)),
}
PROVIDED = {OBS_STATE: (4,), ULTRASOUND: (3, 64, 64), OVERHEAD: (3, 48, 64), "extra": (1,)}
NAMES = ["probe.x", "probe.y", "phase", "plan.x"]


def test_matching_inputs_and_extra_provided_features_pass():
    assert input_mismatches(REQUIRED, PROVIDED, NAMES, list(NAMES)) == []
    check_inputs(REQUIRED, PROVIDED, NAMES, NAMES)


def test_a_missing_camera_is_named():
    provided = {k: v for k, v in PROVIDED.items() if k != OVERHEAD}
    (problem,) = input_mismatches(REQUIRED, provided)
    assert problem.startswith(f"camera {OVERHEAD!r} is missing")


def test_another_image_size_and_state_width_are_named():
    provided = {**PROVIDED, ULTRASOUND: (3, 128, 128), OBS_STATE: (5,)}
    problems = input_mismatches(REQUIRED, provided)
    assert len(problems) == 2
    assert any(ULTRASOUND in p and "(3, 128, 128)" in p and "(3, 64, 64)" in p for p in problems)
    assert any(OBS_STATE in p and "(5,)" in p for p in problems)


def test_a_reordered_state_layout_of_the_same_width_is_refused_by_name():
    swapped = ["probe.y", "probe.x", "phase", "plan.x"]
    with pytest.raises(FeatureMismatchError) as error:
        check_inputs(REQUIRED, PROVIDED, NAMES, swapped, source="the robot")
    message = str(error.value)
    assert message.startswith("the checkpoint does not fit the robot")
    assert "[0] 'probe.x' vs 'probe.y'" in message and "[1] 'probe.y' vs 'probe.x'" in message


def test_phase_act_refuses_a_first_batch_without_the_ultrasound_size_it_was_trained_on(
    tmp_path,
):
    from lerobot_daiss.testing.tiny_policy import untrained_phase_act

    policy, pre, _ = untrained_phase_act(tmp_path, chunk_size=4, n_action_steps=4)
    (n_state,) = policy.config.input_features[OBS_STATE].shape
    key = policy.config.ultrasound_key
    batch = {
        OBS_STATE: torch.zeros(1, n_state),
        key: torch.zeros(1, 3, 32, 32),  # trained on 64 × 64
        "task": [""],
    }
    with pytest.raises(FeatureMismatchError, match=rf"{key}.*\(3, 32, 32\).*\(3, 64, 64\)"):
        policy.select_action(pre(batch))
