"""All features of one frame, and the detector thresholds that reach them."""

from __future__ import annotations

import numpy as np
import pytest
from bmode_images import BEAM_DOWN, GEOMETRY, probe_over

from lerobot_daiss.perception import (
    ContactConfig,
    DetectorConfig,
    NeedleConfig,
    TargetConfig,
    detect_contact,
    detect_needle,
    detect_target,
    extract_features,
)
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator


def frame_with_target_and_needle() -> np.ndarray:
    """The default phantom seen 4 mm beside its lesion, a needle in plane above it."""
    phantom = PhantomSpec()
    simulator = UltrasoundSimulator(phantom, seed=0)
    p = probe_over(phantom.target_centre, lateral=-0.004)
    tip = phantom.target_centre + [-0.007, 0.0, 0.012]
    tail = tip + 0.12 * np.array([-np.cos(0.7), 0.0, np.sin(0.7)])
    return simulator.render(BEAM_DOWN, p, True, (tip, tail))


@pytest.mark.parametrize(
    "image", [np.zeros((128, 64), np.uint8), np.zeros((128, 128), np.float32), np.zeros(5)]
)
def test_detectors_reject_images_of_the_wrong_shape_or_type(image: np.ndarray) -> None:
    for detect in (detect_contact, detect_target, detect_needle, extract_features):
        with pytest.raises(ValueError, match="image"):
            detect(image, GEOMETRY)


def test_features_of_a_black_frame() -> None:
    features = extract_features(np.zeros((128, 128), np.uint8), GEOMETRY)
    assert not features.contact.in_contact
    assert not features.target.visible and not features.needle.visible


def test_default_thresholds_reproduce_the_features_of_a_fixed_frame() -> None:
    """Figures of the detectors before their thresholds moved into `DetectorConfig`."""
    image = frame_with_target_and_needle()
    assert int(image.sum()) == 1501850  # the same frame (else the simulator changed)
    features = extract_features(image, GEOMETRY)
    assert features == extract_features(image, GEOMETRY, DetectorConfig())
    contact, target, needle = features.contact, features.target, features.needle
    assert contact.in_contact and contact.coverage == 1.0
    assert contact.mean_intensity == pytest.approx(105.95097351074219, rel=1e-9)
    assert target.visible and target.confidence == 1.0
    np.testing.assert_allclose(target.centroid_px, (63.96747967479675, 50.666666666666664))
    np.testing.assert_allclose(target.centroid, (-0.004010416666666669, 0.030219131097560976))
    assert target.radius == pytest.approx(0.0022982520366956506, rel=1e-9)
    assert needle.visible
    assert needle.angle == pytest.approx(0.7104409690710708, rel=1e-9)
    np.testing.assert_allclose(needle.tip_px, (40.003517515498736, 30.28590440736507))
    np.testing.assert_allclose(needle.tip, (-0.010379404872698415, 0.018986023835390033))
    assert needle.length == pytest.approx(0.012067013641671308, rel=1e-9)


@pytest.mark.parametrize(
    ("config", "absent"),
    [
        (DetectorConfig(contact=ContactConfig(dark_level=120.0)), "contact"),
        (DetectorConfig(target=TargetConfig(max_radius=1.5e-3)), "target"),
        (DetectorConfig(needle=NeedleConfig(min_length=0.02)), "needle"),
    ],
)
def test_each_threshold_group_reaches_its_detector(config: DetectorConfig, absent: str) -> None:
    """With the defaults this frame shows all three (see above); one changed group hides
    its feature (and without contact nothing is looked for)."""
    features = extract_features(frame_with_target_and_needle(), GEOMETRY, config)
    seen = {
        "contact": features.contact.in_contact,
        "target": features.target.visible,
        "needle": features.needle.visible,
    }
    expected = dict.fromkeys(seen, absent != "contact")
    expected[absent] = False
    assert seen == expected
