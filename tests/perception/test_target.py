"""Target (lesion) detection on simulated and synthetic images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from bmode_images import BEAM_DOWN, GEOMETRY, probe_over, textured
from scipy.spatial.transform import Rotation

from lerobot_daiss.perception import (
    NEEDLE_NOT_VISIBLE,
    ImagingGeometry,
    NeedleDetection,
    TargetConfig,
    detect_target,
    extract_features,
    frame_point_to_image,
    needle_shadow_mask,
)
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator

LARGE_LESION_SEEDS = [s for s in range(40) if PhantomSpec.from_seed(s).lesion.radius >= 0.003][:5]
SMALL_LESION_SEEDS = [s for s in range(60) if PhantomSpec.from_seed(s).lesion.radius < 0.0024][:4]
"""Lesions of 4–4.8 mm diameter: a 3–3.8 mm dark interior inside the 0.5 mm capsule."""


@pytest.mark.parametrize("size", [128, 256])
@pytest.mark.parametrize("seed", LARGE_LESION_SEEDS)
@pytest.mark.parametrize("elevation_fraction", [0.0, 0.4])
def test_target_is_found_where_the_plane_cuts_the_lesion(
    seed: int, size: int, elevation_fraction: float
) -> None:
    phantom = PhantomSpec.from_seed(seed)
    simulator = UltrasoundSimulator(phantom, size, size, seed=seed)
    p = probe_over(phantom.target_centre, elevation_fraction * phantom.lesion.radius)
    image = simulator.render(BEAM_DOWN, p, True)
    lateral, elevation, depth = frame_point_to_image(phantom.target_centre, BEAM_DOWN, p)
    target = detect_target(image, simulator.geometry)
    assert target.visible and target.confidence >= 0.5
    assert np.hypot(target.centroid[0] - lateral, target.centroid[1] - depth) < 1.0e-3
    section_radius = np.sqrt(phantom.lesion.radius**2 - elevation**2)
    assert abs(target.radius - section_radius) < 1.5e-3
    row, col = simulator.geometry.image_to_pixel(*target.centroid)
    np.testing.assert_allclose((row, col), target.centroid_px)


@pytest.mark.parametrize("seed", range(8))
def test_target_is_not_visible_when_the_plane_misses_it(seed: int) -> None:
    phantom = PhantomSpec.from_seed(seed)
    simulator = UltrasoundSimulator(phantom, seed=seed)
    for side in (-1, 1):
        p = probe_over(phantom.target_centre, side * (phantom.lesion.radius + 0.001))
        target = detect_target(simulator.render(BEAM_DOWN, p, True), simulator.geometry)
        assert not target.visible
        assert np.isnan(target.centroid[0]) or target.confidence < 0.5


def test_anechoic_vessel_is_not_taken_for_the_target() -> None:
    phantom = PhantomSpec()  # vessel along y at x = 14 mm: in every plane y = const
    simulator = UltrasoundSimulator(phantom, seed=2)
    p = probe_over(phantom.target_centre, phantom.lesion.radius + 0.004, lateral=-0.008)
    image = simulator.render(BEAM_DOWN, p, True)
    vessel_row, vessel_col = simulator.geometry.image_to_pixel(0.006, 0.024)
    assert image[round(vessel_row), round(vessel_col)] < 30  # the lumen is in view
    assert not detect_target(image, simulator.geometry).visible


def test_target_position_maps_to_the_lesion_centre() -> None:
    phantom = PhantomSpec.from_seed(LARGE_LESION_SEEDS[0])
    simulator = UltrasoundSimulator(phantom, seed=0)
    R = Rotation.from_euler("z", 0.4).as_matrix() @ BEAM_DOWN
    p = phantom.target_centre - R @ [0.004, 0.0, -phantom.target_centre[2]]
    target = detect_target(simulator.render(R, p, True), simulator.geometry)
    assert target.visible
    assert np.linalg.norm(target.position_in_frame(R, p) - phantom.target_centre) < 1.0e-3


def test_target_detector_finds_a_dark_disc_in_a_synthetic_image() -> None:
    """Not a simulator image: a dark disc with a bright rim drawn on a speckle texture."""
    geometry = ImagingGeometry()
    image = textured(np.random.default_rng(3))
    row, col = geometry.image_to_pixel(-0.006, 0.035)
    axes = (round(0.004 / geometry.col_spacing), round(0.004 / geometry.row_spacing))
    centre = (round(col), round(row))
    cv2.ellipse(image, centre, axes, 0, 0, 360, 150.0, thickness=2)
    cv2.ellipse(image, centre, (axes[0] - 2, axes[1] - 2), 0, 0, 360, 50.0, thickness=-1)
    image = np.clip(image, 0, 255).astype(np.uint8)
    target = detect_target(image, geometry)
    assert target.visible
    assert np.hypot(target.centroid[0] + 0.006, target.centroid[1] - 0.035) < 0.5e-3
    assert 0.002 < target.radius < 0.0045
    assert not detect_target(image, geometry, TargetConfig(max_radius=0.003)).visible
    assert not detect_target(
        np.clip(textured(np.random.default_rng(4)), 0, 255).astype(np.uint8), geometry
    ).visible


def test_small_lesion_is_found_off_its_centre() -> None:
    """A 4–4.8 mm lesion cut 0.6 mm off its centre (as beside an inserted needle): a dark
    disc only ~3 mm across, a few speckle cells, between the capsule's echoes."""
    hits = 0
    for seed in SMALL_LESION_SEEDS:
        phantom = PhantomSpec.from_seed(seed)
        simulator = UltrasoundSimulator(phantom, seed=seed)
        for lateral in (-0.006, -0.002, 0.002, 0.006):
            p = probe_over(phantom.target_centre, 0.0006, lateral=lateral)
            target = detect_target(simulator.render(BEAM_DOWN, p, True), simulator.geometry)
            true_lateral, _, true_depth = frame_point_to_image(phantom.target_centre, BEAM_DOWN, p)
            miss = np.hypot(target.centroid[0] - true_lateral, target.centroid[1] - true_depth)
            hits += bool(target.visible and miss < 1.0e-3)
    assert hits >= 14, f"{hits} of 16 small-lesion views found"


def test_measured_radius_is_the_dark_interior() -> None:
    """The radius is the half-way edge of the dark interior: inside the capsule, so it falls
    short of the interior's cross-section by a fraction of a millimetre (the PSF and the
    capsule's echoes narrow it), the same for every lesion size."""
    shortfall = []
    for seed in LARGE_LESION_SEEDS + SMALL_LESION_SEEDS:
        phantom = PhantomSpec.from_seed(seed)
        simulator = UltrasoundSimulator(phantom, seed=seed)
        target = detect_target(
            simulator.render(BEAM_DOWN, probe_over(phantom.target_centre), True),
            simulator.geometry,
        )
        assert target.visible
        interior = phantom.lesion.radius - phantom.lesion_rim_thickness
        shortfall.append(interior - target.radius)
    assert 0.3e-3 < np.mean(shortfall) < 1.0e-3
    assert np.std(shortfall) < 0.3e-3


def _disc_on_speckle(fill, seed: int, radius: float = 0.002) -> np.ndarray:
    """Speckle texture with a bright 2-px rim of ``radius`` (m) whose inside is ``fill``'s
    float image there."""
    rng = np.random.default_rng(seed)
    image = textured(rng)
    row, col = GEOMETRY.image_to_pixel(0.004, 0.03)
    axes = (round(radius / GEOMETRY.col_spacing), round(radius / GEOMETRY.row_spacing))
    centre = (round(col), round(row))
    cv2.ellipse(image, centre, axes, 0, 0, 360, 150.0, thickness=2)
    inside = np.zeros(image.shape, np.uint8)
    cv2.ellipse(inside, centre, (axes[0] - 2, axes[1] - 2), 0, 0, 360, 1, thickness=-1)
    image[inside > 0] = fill(rng)[inside > 0]
    return np.clip(image, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("seed", range(4))
def test_cluster_of_speckle_nulls_is_not_a_lesion(seed: int) -> None:
    """The same small rimmed disc: filled with weak (grey) speckle it is a lesion; mostly
    black pixels (speckle nulls, nothing scattering in between) are not."""
    lesion = _disc_on_speckle(lambda rng: textured(rng, level=50.0), seed)
    nulls = _disc_on_speckle(
        lambda rng: np.where(rng.uniform(size=GEOMETRY.shape) < 0.7, 0.0, 110.0), seed
    )
    assert detect_target(lesion, GEOMETRY).visible
    assert not detect_target(nulls, GEOMETRY).visible


def test_needle_shadow_is_not_taken_for_the_target() -> None:
    """The needle in plane, the lesion out of it: the dark acoustic shadow below the needle
    holds darker speckle patches, which only the needle mask tells from a lesion."""
    unmasked = 0
    for seed in range(4):
        phantom = PhantomSpec.from_seed(seed)
        simulator = UltrasoundSimulator(phantom, seed=seed)
        p = probe_over(phantom.target_centre, phantom.lesion.radius + 0.003, lateral=0.0)
        for depth, degrees in ((0.02, 35), (0.03, 45), (0.04, 55)):
            tip = p + np.array([-0.004, 0.0, -depth])
            angle = np.radians(degrees)
            tail = tip + 0.12 * np.array([np.cos(angle), 0.0, np.sin(angle)])
            image = simulator.render(BEAM_DOWN, p, True, (tip, tail))
            features = extract_features(image, GEOMETRY)
            assert features.needle.visible
            assert not features.target.visible, (seed, depth)
            unmasked += detect_target(image, GEOMETRY).visible
    assert unmasked > 0  # without the needle the same images do fool the detector


def test_needle_shadow_mask_covers_the_line_and_the_beam_lines_below() -> None:
    angle = np.radians(135)  # from the shallow end at +lateral down to the tip at −lateral
    needle = NeedleDetection(True, angle, (0.0, 0.0), (-0.005, 0.03), 0.02)
    mask = needle_shadow_mask(needle, GEOMETRY, margin=0.0)
    shallow_lateral = -0.005 - 0.02 * np.cos(angle)  # +0.0091
    laterals, depths = GEOMETRY.laterals(), GEOMETRY.depths()

    def at(lateral, depth):
        return mask[np.argmin(np.abs(depths - depth)), np.argmin(np.abs(laterals - lateral))]

    line_depth_at_0 = 0.03 - 0.005 * np.tan(np.pi - angle)  # the line at lateral 0
    assert at(0.0, line_depth_at_0 + 0.002) and at(0.0, 0.055)  # on and below the line
    assert not at(0.0, line_depth_at_0 - 0.002)  # above it: tissue in front of the needle
    assert not at(-0.008, 0.05) and not at(shallow_lateral + 0.003, 0.05)  # beside it
    assert not needle_shadow_mask(NEEDLE_NOT_VISIBLE, GEOMETRY, margin=0.001).any()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"min_radius": 0.008}, "min_radius .* must be below max_radius"),
        ({"max_shadowed_share": 2.0}, "max_shadowed_share is a share"),
        ({"speckle_cell": 0.0}, "speckle_cell must be a positive number"),
        ({"tissue_floor": True}, "tissue_floor must be a positive number"),
    ],
)
def test_target_config_rejects_unusable_thresholds(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        TargetConfig(**kwargs)
