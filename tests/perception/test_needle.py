"""Needle detection: a bright straight line, in plane or not."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from bmode_images import BEAM_DOWN, GEOMETRY, probe_over, textured

from lerobot_daiss.perception import NeedleConfig, detect_needle
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator


def render_needle(size: int, tip_image: tuple[float, float], angle: float, elevation=0.0):
    """Image of a needle whose tip is at ``tip_image`` (lateral, depth) and which runs at
    ``angle`` (the detector's convention) towards the tip, ``elevation`` off the plane."""
    phantom = PhantomSpec.from_seed(1)
    simulator = UltrasoundSimulator(phantom, size, size, seed=1)
    p = np.array([-0.01, 0.0, 0.0])
    tip = p + np.array([tip_image[0], -elevation, -tip_image[1]])
    tail = tip - 0.12 * np.array([np.cos(angle), 0.0, -np.sin(angle)])
    return simulator, simulator.render(BEAM_DOWN, p, True, (tip, tail))


@pytest.mark.parametrize("size", [128, 256])
@pytest.mark.parametrize("degrees", [25, 45, 62, 180 - 35, 180 - 55])
def test_in_plane_needle_is_found_at_its_angle_and_tip(size: int, degrees: float) -> None:
    tip = (0.004, 0.03)
    simulator, image = render_needle(size, tip, np.radians(degrees))
    needle = detect_needle(image, simulator.geometry)
    assert needle.visible
    assert abs(np.degrees(needle.angle) - degrees) < 3.0
    assert np.hypot(needle.tip[0] - tip[0], needle.tip[1] - tip[1]) < 1.5e-3
    assert needle.length > 0.015
    brighter = NeedleConfig(bright_level=float(image.max()) + 1.0)
    assert not detect_needle(image, simulator.geometry, brighter).visible


def test_needle_5_mm_out_of_plane_is_not_detected() -> None:
    simulator, image = render_needle(128, (0.004, 0.03), np.radians(40), elevation=0.005)
    assert not detect_needle(image, simulator.geometry).visible


def test_needle_crossing_the_plane_is_not_a_line() -> None:
    phantom = PhantomSpec.from_seed(1)
    simulator = UltrasoundSimulator(phantom, seed=1)
    crossing = (np.array([-0.01, 0.03, -0.02]), np.array([-0.01, -0.06, -0.03]))
    image = simulator.render(BEAM_DOWN, np.array([-0.01, 0.0, 0.0]), True, crossing)
    assert image.max() > 200  # the dot is there
    assert not detect_needle(image, simulator.geometry).visible


@pytest.mark.parametrize("seed", range(6))
def test_no_needle_is_found_in_plain_tissue(seed: int) -> None:
    phantom = PhantomSpec.from_seed(seed)
    simulator = UltrasoundSimulator(phantom, seed=seed)
    for p in (probe_over(phantom.target_centre), probe_over(np.asarray(phantom.vessel.point))):
        image = simulator.render(BEAM_DOWN, p, True)
        assert not detect_needle(image, simulator.geometry).visible


def test_needle_detector_measures_angles_in_metres_on_a_synthetic_image() -> None:
    """Pixels are 0.31 mm wide and 0.47 mm tall: the angle must be metric, not in pixels."""
    image = textured(np.random.default_rng(5), level=90.0)
    start, end = (10, 20), (90, 80)  # (col, row)
    cv2.line(image, start, end, 250.0, thickness=2)
    image = np.clip(image, 0, 255).astype(np.uint8)
    needle = detect_needle(image, GEOMETRY)
    expected = np.arctan2(60 * GEOMETRY.row_spacing, 80 * GEOMETRY.col_spacing)
    assert needle.visible
    assert abs(needle.angle - expected) < np.radians(2.0)
    assert np.hypot(needle.tip_px[0] - 80.5, needle.tip_px[1] - 90) < 2.0


def test_needle_config_rejects_unusable_thresholds() -> None:
    with pytest.raises(ValueError, match=r"NeedleConfig\.max_gap must be a positive number"):
        NeedleConfig(max_gap=-0.002)
