"""Ultrasound image features: imaging geometry, contact, target and needle detection."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lerobot_daiss.perception.ultrasound_features import (
    NEEDLE_NOT_VISIBLE,
    ImagingGeometry,
    NeedleDetection,
    check_probe_pose,
    detect_contact,
    detect_needle,
    detect_target,
    extract_features,
    frame_point_to_image,
    image_point_to_frame,
    needle_shadow_mask,
)
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator

BEAM_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
"""Probe pointing straight down: array along +x, elevation along -y, beam along -z."""
GEOMETRY = ImagingGeometry()
LARGE_LESION_SEEDS = [s for s in range(40) if PhantomSpec.from_seed(s).lesion.radius >= 0.003][:5]
SMALL_LESION_SEEDS = [s for s in range(60) if PhantomSpec.from_seed(s).lesion.radius < 0.0024][:4]
"""Lesions of 4–4.8 mm diameter: a 3–3.8 mm dark interior inside the 0.5 mm capsule."""


def probe_over(point: np.ndarray, elevation_offset: float = 0.0, lateral: float = 0.003):
    """Probe position on the surface whose plane is ``elevation_offset`` from ``point``."""
    return np.array([point[0] - lateral, point[1] - elevation_offset, 0.0])


def textured(rng: np.random.Generator, shape=(128, 128), level: float = 110.0) -> np.ndarray:
    """Speckle-like float texture around ``level``: the log envelope (60 dB shown in 255
    grey levels) of blurred complex Gaussian noise."""
    iq = rng.standard_normal((*shape, 2)).astype(np.float32)
    iq = cv2.GaussianBlur(iq, (0, 0), sigmaX=1.4, sigmaY=0.6)
    envelope = np.hypot(iq[..., 0], iq[..., 1])
    return level + 255 / 60 * 20 * np.log10(envelope / envelope.mean())


# --- geometry ------------------------------------------------------------------------------


def test_pixel_centres_span_the_aperture_and_depth() -> None:
    geometry = ImagingGeometry(height_px=100, width_px=80, lateral_width=0.04, max_depth=0.05)
    lateral, depth = geometry.pixel_to_image(np.array([0, 99]), np.array([0, 79]))
    np.testing.assert_allclose(lateral, [-0.02 + 0.00025, 0.02 - 0.00025])
    np.testing.assert_allclose(depth, [0.00025, 0.05 - 0.00025])
    np.testing.assert_allclose(geometry.laterals()[[0, -1]], lateral)
    np.testing.assert_allclose(geometry.depths()[[0, -1]], depth)


def test_pixel_and_image_coordinates_round_trip() -> None:
    rows, cols = np.random.default_rng(0).uniform(-5, 130, size=(2, 50))
    back_rows, back_cols = GEOMETRY.image_to_pixel(*GEOMETRY.pixel_to_image(rows, cols))
    np.testing.assert_allclose(back_rows, rows)
    np.testing.assert_allclose(back_cols, cols)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"height_px": 1}, "height_px"), ({"width_px": 12.5}, "width_px"), ({"max_depth": 0}, "max")],
)
def test_geometry_rejects_invalid_values(kwargs: dict, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        ImagingGeometry(**kwargs)


@pytest.mark.parametrize("seed", range(5))
def test_image_points_map_to_the_frame_and_back(seed: int) -> None:
    rng = np.random.default_rng(seed)
    R = Rotation.random(random_state=seed).as_matrix()
    p = rng.uniform(-0.5, 0.5, 3)
    lateral, depth = rng.uniform(-0.02, 0.02, (4, 6)), rng.uniform(0, 0.06, (4, 6))
    points = image_point_to_frame(lateral, depth, R, p)
    assert points.shape == (4, 6, 3)
    np.testing.assert_allclose(points[1, 2], p + R @ [lateral[1, 2], 0.0, depth[1, 2]])
    back_lateral, elevation, back_depth = frame_point_to_image(points, R, p)
    np.testing.assert_allclose(back_lateral, lateral, atol=1e-12)
    np.testing.assert_allclose(back_depth, depth, atol=1e-12)
    np.testing.assert_allclose(elevation, 0.0, atol=1e-12)


def test_image_depth_points_along_the_beam() -> None:
    point = image_point_to_frame(0.01, 0.03, BEAM_DOWN, np.array([0.1, 0.2, 0.0]))
    np.testing.assert_allclose(point, [0.11, 0.2, -0.03])


@pytest.mark.parametrize(
    ("R", "p", "name"),
    [
        (np.eye(3) * 1.01, np.zeros(3), "probe_R"),
        (np.diag([1.0, 1.0, -1.0]), np.zeros(3), "probe_R"),
        (np.eye(4), np.zeros(3), "probe_R"),
        (np.eye(3), np.array([0.0, np.nan, 0.0]), "probe_p"),
        (np.eye(3), np.zeros((3, 1)), "probe_p"),
    ],
)
def test_invalid_poses_raise_naming_the_value(R, p, name: str) -> None:
    with pytest.raises(ValueError, match=name):
        check_probe_pose(R, p)
    with pytest.raises(ValueError, match=name):
        image_point_to_frame(0.0, 0.01, R, p)


@pytest.mark.parametrize(
    "image", [np.zeros((128, 64), np.uint8), np.zeros((128, 128), np.float32), np.zeros(5)]
)
def test_detectors_reject_images_of_the_wrong_shape_or_type(image: np.ndarray) -> None:
    for detect in (detect_contact, detect_target, detect_needle, extract_features):
        with pytest.raises(ValueError, match="image"):
            detect(image, GEOMETRY)


# --- contact -------------------------------------------------------------------------------


def test_black_image_is_no_contact() -> None:
    contact = detect_contact(np.zeros((128, 128), np.uint8), GEOMETRY)
    assert not contact.in_contact and contact.coverage == 0.0


def test_simulated_tissue_is_contact() -> None:
    image = UltrasoundSimulator(PhantomSpec(), seed=0).render(BEAM_DOWN, np.zeros(3), True)
    contact = detect_contact(image, GEOMETRY)
    assert contact.in_contact and contact.coverage > 0.95


def test_contact_coverage_counts_coupled_columns() -> None:
    image = np.clip(textured(np.random.default_rng(1)), 0, 255).astype(np.uint8)
    image[:, :80] = 0
    contact = detect_contact(image, GEOMETRY)
    assert contact.coverage == pytest.approx(48 / 128, abs=0.03)
    assert not contact.in_contact


def test_uniform_bright_bands_without_speckle_are_no_contact() -> None:
    """Ring-down of an uncoupled probe: horizontal bands, no lateral texture."""
    bands = (120 + 60 * np.sin(np.arange(128) / 3.0))[:, None] * np.ones((1, 128))
    assert not detect_contact(bands.astype(np.uint8), GEOMETRY).in_contact


# --- target --------------------------------------------------------------------------------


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
    assert not needle_shadow_mask(NEEDLE_NOT_VISIBLE, GEOMETRY).any()


# --- needle --------------------------------------------------------------------------------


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


# --- all features --------------------------------------------------------------------------


def test_features_of_a_black_frame() -> None:
    features = extract_features(np.zeros((128, 128), np.uint8), GEOMETRY)
    assert not features.contact.in_contact
    assert not features.target.visible and not features.needle.visible


def test_features_of_a_frame_with_target_and_needle() -> None:
    phantom = PhantomSpec()
    simulator = UltrasoundSimulator(phantom, seed=0)
    p = probe_over(phantom.target_centre, lateral=-0.004)
    tip = phantom.target_centre + [-0.007, 0.0, 0.012]
    tail = tip + 0.12 * np.array([-np.cos(0.7), 0.0, np.sin(0.7)])
    features = extract_features(simulator.render(BEAM_DOWN, p, True, (tip, tail)), GEOMETRY)
    assert features.contact.in_contact
    assert features.target.visible and features.needle.visible
