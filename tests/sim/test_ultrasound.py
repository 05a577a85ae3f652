"""The gel phantom and the simulated B-mode ultrasound."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from lerobot_daiss.perception import frame_point_to_image, image_point_to_frame
from lerobot_daiss.sim.phantom import Label, PhantomSpec, Sphere
from lerobot_daiss.sim.ultrasound import ScannerSettings, UltrasoundSimulator

BEAM_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
"""Probe pointing straight down: array along +x, elevation along -y, beam along -z."""
ON_SURFACE = np.zeros(3)
QUIET = ScannerSettings(electronic_noise=0.0)


@pytest.fixture(scope="module")
def phantom() -> PhantomSpec:
    """Default phantom: lesion r 3.5 mm at 30 mm under the origin, vessel along y at x 14 mm."""
    return PhantomSpec()


@pytest.fixture(scope="module")
def simulator(phantom: PhantomSpec) -> UltrasoundSimulator:
    return UltrasoundSimulator(phantom, 128, 128, seed=7)


def pixel_labels(simulator: UltrasoundSimulator, R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Ground-truth label of every pixel centre of the image of pose (R, p)."""
    geometry = simulator.geometry
    lateral, depth = np.meshgrid(geometry.laterals(), geometry.depths())
    return simulator.phantom.label_at(image_point_to_frame(lateral, depth, R, p))


def needle_from(tip: np.ndarray, angle: float, side: float = -1.0) -> tuple:
    """A 12 cm needle in the plane y = tip_y ending at ``tip``, rising at ``angle`` (rad)
    from the horizontal towards lateral ``side`` (−1: its tail is at smaller x)."""
    tail = tip + 0.12 * np.array([side * np.cos(angle), 0.0, np.sin(angle)])
    return tip, tail


# --- phantom -------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(60))
def test_sampled_phantom_is_within_its_ranges(seed: int) -> None:
    spec = PhantomSpec.from_seed(seed)
    lesion_depth = -spec.lesion.centre[2]
    assert 0.002 <= spec.lesion.radius <= 0.005  # diameter 4–10 mm
    assert 0.015 <= lesion_depth <= 0.050
    assert 0.008 <= spec.layer_depth <= 0.012
    assert lesion_depth - spec.lesion.radius > spec.layer_depth + spec.layer_thickness
    offset = spec.target_centre - np.asarray(spec.vessel.point)
    direction = np.asarray(spec.vessel.direction)
    axis_distance = np.linalg.norm(offset - offset.dot(direction) * direction)
    assert axis_distance > spec.lesion.radius + spec.vessel.radius
    assert spec.label_at(spec.target_centre) == Label.LESION


def test_from_seed_is_deterministic_and_varies() -> None:
    assert PhantomSpec.from_seed(3) == PhantomSpec.from_seed(3)
    assert PhantomSpec.from_seed(3).lesion != PhantomSpec.from_seed(4).lesion


def test_label_lookup_at_known_points(phantom: PhantomSpec) -> None:
    centre = phantom.target_centre
    rim = centre + [phantom.lesion.radius - phantom.lesion_rim_thickness / 2, 0, 0]
    vessel_axis = np.asarray(phantom.vessel.point)
    vessel_wall = vessel_axis + [0, 0, phantom.vessel.radius - phantom.vessel_wall_thickness / 2]
    layer = [-0.04, 0.0, -(phantom.layer_depth + phantom.layer_thickness / 2)]
    points = np.array(
        [centre, rim, vessel_axis, vessel_wall, layer, [-0.04, 0, -0.005], [0, 0, 0.001]]
    )
    expected = [
        Label.LESION,
        Label.LESION_RIM,
        Label.VESSEL_LUMEN,
        Label.VESSEL_WALL,
        Label.LAYER,
        Label.GEL,
        Label.AIR,
    ]
    np.testing.assert_array_equal(phantom.label_at(points), expected)
    outside = [[0.061, 0, -0.01], [0, 0.051, -0.01], [0, 0, -0.071]]
    np.testing.assert_array_equal(phantom.label_at(outside), Label.AIR)


def test_label_lookup_is_vectorised(phantom: PhantomSpec) -> None:
    points = np.random.default_rng(0).uniform(-0.05, 0.0, size=(4, 5, 3))
    labels = phantom.label_at(points)
    assert labels.shape == (4, 5) and labels.dtype == np.uint8
    assert labels[1, 2] == phantom.label_at(points[1, 2])
    with pytest.raises(ValueError, match="points"):
        phantom.label_at(np.zeros((4, 2)))


def test_phantom_rejects_a_lesion_outside_the_block() -> None:
    with pytest.raises(ValueError, match="lesion"):
        PhantomSpec(lesion=Sphere(centre=(0.0, 0.0, -0.001), radius=0.004))
    with pytest.raises(ValueError, match="size"):
        PhantomSpec(size=(0.12, -0.1, 0.07))


def test_scanner_settings_reject_invalid_values() -> None:
    with pytest.raises(ValueError, match="psf_sigma_axial"):
        ScannerSettings(psf_sigma_axial=0.0)
    with pytest.raises(ValueError, match="needle_shadow"):
        ScannerSettings(needle_shadow=1.5)


# --- image basics --------------------------------------------------------------------------


@pytest.mark.parametrize("in_contact", [False, 0, 0.0])
def test_no_contact_gives_a_black_image(simulator: UltrasoundSimulator, in_contact) -> None:
    image = simulator.render(BEAM_DOWN, ON_SURFACE, in_contact)
    assert image.shape == (128, 128) and image.dtype == np.uint8
    assert not image.any()


def test_partial_coupling_darkens_the_image(simulator: UltrasoundSimulator) -> None:
    full = simulator.render(BEAM_DOWN, ON_SURFACE, True).mean()
    weak = simulator.render(BEAM_DOWN, ON_SURFACE, 0.1).mean()
    assert 10 < weak < full - 20


@pytest.mark.parametrize("shape", [(128, 128), (96, 160), (256, 256)])
def test_image_has_the_requested_shape(phantom: PhantomSpec, shape: tuple[int, int]) -> None:
    image = UltrasoundSimulator(phantom, *shape, seed=0).render(BEAM_DOWN, ON_SURFACE, True)
    assert image.shape == shape and image.dtype == np.uint8
    assert 60 < image.mean() < 160


def test_same_seed_and_pose_give_the_same_image(phantom: PhantomSpec) -> None:
    needle = needle_from(np.array([-0.005, 0.0, -0.02]), 0.6)
    first = UltrasoundSimulator(phantom, seed=11).render(BEAM_DOWN, ON_SURFACE, True, needle)
    again = UltrasoundSimulator(phantom, seed=11)
    np.testing.assert_array_equal(first, again.render(BEAM_DOWN, ON_SURFACE, True, needle))
    np.testing.assert_array_equal(first, again.render(BEAM_DOWN, ON_SURFACE, True, needle))


def test_different_seeds_give_different_speckle(phantom: PhantomSpec) -> None:
    a = UltrasoundSimulator(phantom, seed=1).render(BEAM_DOWN, ON_SURFACE, True)
    b = UltrasoundSimulator(phantom, seed=2).render(BEAM_DOWN, ON_SURFACE, True)
    assert np.abs(a.astype(float) - b).mean() > 10


def test_speckle_moves_with_the_tissue(phantom: PhantomSpec) -> None:
    """Sliding the probe by k columns slides the speckle by k columns (not re-randomised)."""
    simulator = UltrasoundSimulator(phantom, seed=5, settings=QUIET)
    k = 10
    shift = np.array([k * simulator.geometry.col_spacing, 0.0, 0.0])
    before = simulator.render(BEAM_DOWN, ON_SURFACE, True)[:, k + 8 : -8].astype(float)
    after = simulator.render(BEAM_DOWN, ON_SURFACE + shift, True)[:, 8 : -8 - k].astype(float)
    other = UltrasoundSimulator(phantom, seed=6, settings=QUIET)
    unrelated = other.render(BEAM_DOWN, ON_SURFACE + shift, True)[:, 8 : -8 - k].astype(float)
    assert np.corrcoef(before.ravel(), after.ravel())[0, 1] > 0.95
    assert np.corrcoef(before.ravel(), unrelated.ravel())[0, 1] < 0.5


# --- anatomy -------------------------------------------------------------------------------


def test_lesion_is_dark_with_a_bright_rim(simulator: UltrasoundSimulator) -> None:
    image = simulator.render(BEAM_DOWN, ON_SURFACE, True).astype(float)
    labels = pixel_labels(simulator, BEAM_DOWN, ON_SURFACE)
    lesion_rows = np.nonzero((labels == Label.LESION).any(axis=1))[0]
    band = np.zeros_like(labels, bool)
    band[lesion_rows] = True
    gel = image[band & (labels == Label.GEL)].mean()
    assert image[labels == Label.LESION].mean() < 0.7 * gel
    assert image[labels == Label.LESION_RIM].mean() > gel + 10


def test_vessel_is_anechoic_with_a_bright_wall(simulator: UltrasoundSimulator) -> None:
    image = simulator.render(BEAM_DOWN, ON_SURFACE, True).astype(float)
    labels = pixel_labels(simulator, BEAM_DOWN, ON_SURFACE)
    core = np.ones((5, 7), np.uint8)  # about 1 mm each way: away from the blurred wall
    lumen = cv2.erode((labels == Label.VESSEL_LUMEN).astype(np.uint8), core).astype(bool)
    lesion = cv2.erode((labels == Label.LESION).astype(np.uint8), core).astype(bool)
    assert lumen.sum() > 10 and lesion.sum() > 10
    assert image[lumen].mean() < 0.5 * image[lesion].mean()
    assert image[labels == Label.VESSEL_WALL].mean() > image[labels == Label.GEL].mean()


def test_layer_boundary_is_bright_at_its_depth(simulator: UltrasoundSimulator) -> None:
    phantom, geometry = simulator.phantom, simulator.geometry
    image = simulator.render(BEAM_DOWN, ON_SURFACE + [-0.025, 0, 0], True).astype(float)
    profile = image.mean(axis=1)
    depths = geometry.depths()
    shallow = depths < 0.020
    brightest = depths[shallow][np.argmax(profile[shallow])]
    top, bottom = phantom.layer_depth, phantom.layer_depth + phantom.layer_thickness
    assert top - 0.001 <= brightest <= bottom + 0.001
    in_layer = (depths > top + 0.0005) & (depths < bottom - 0.0005)
    above = (depths > 0.003) & (depths < top - 0.001)
    assert profile[in_layer].mean() > profile[above].mean() + 10


def test_depth_attenuation_shows_without_time_gain_compensation(phantom: PhantomSpec) -> None:
    flat = UltrasoundSimulator(phantom, seed=0, settings=ScannerSettings(tgc_compensation=0.0))
    image = flat.render(BEAM_DOWN, ON_SURFACE + [-0.03, 0, 0], True).astype(float)
    assert image[-20:].mean() < image[:20].mean() - 40


def test_air_gap_under_the_probe_gives_no_image(simulator: UltrasoundSimulator) -> None:
    """Lifted 1 cm: nothing crosses the air; only receiver noise, raised by TGC, shows deep."""
    lifted = simulator.render(BEAM_DOWN, ON_SURFACE + [0, 0, 0.01], True)
    assert lifted[:64].max() < 10
    assert lifted.mean() < 10


# --- needle --------------------------------------------------------------------------------


def needle_pixels(simulator: UltrasoundSimulator, tip: np.ndarray, tail: np.ndarray):
    """(rows, cols) of the needle axis inside the gel and the image, from the geometry."""
    geometry = simulator.geometry
    points = tail + np.linspace(0, 1, 2000)[:, None] * (tip - tail)
    lateral, _, depth = frame_point_to_image(points[points[:, 2] < 0], BEAM_DOWN, ON_SURFACE)
    rows, cols = geometry.image_to_pixel(lateral, depth)
    inside = (rows >= 0) & (rows < geometry.height_px - 0.5) & (cols >= 0) & (cols < 127.5)
    return np.round(rows[inside]).astype(int), np.round(cols[inside]).astype(int)


def test_needle_is_a_bright_line_casting_a_shadow(simulator: UltrasoundSimulator) -> None:
    tip, tail = needle_from(np.array([-0.004, 0.0, -0.015]), np.radians(30))
    image = simulator.render(BEAM_DOWN, ON_SURFACE, True, (tip, tail)).astype(float)
    rows, cols = needle_pixels(simulator, tip, tail)
    assert image[rows, cols].mean() > 200
    tip_col = cols.max()
    below = image[70:100, 5 : tip_col - 5]  # 33–47 mm deep, under the needle
    beside = image[70:100, tip_col + 5 : tip_col + 25]  # same depth, no needle above
    assert below.mean() < 0.8 * beside.mean()


def test_needle_has_a_reverberation_tail(phantom: PhantomSpec) -> None:
    needle = needle_from(np.array([0.0, 0.0, -0.02]), np.radians(20))
    with_tail = UltrasoundSimulator(phantom, seed=3, settings=QUIET)
    without = UltrasoundSimulator(
        phantom, seed=3, settings=dataclasses.replace(QUIET, reverberation_count=0)
    )
    a = with_tail.render(BEAM_DOWN, ON_SURFACE, True, needle).astype(float)
    b = without.render(BEAM_DOWN, ON_SURFACE, True, needle).astype(float)
    rows, cols = needle_pixels(with_tail, *needle)
    first_echo = round(QUIET.reverberation_spacing / with_tail.geometry.row_spacing)
    echo_rows = np.clip(rows + first_echo, 0, 127)
    assert a[echo_rows, cols].mean() > b[echo_rows, cols].mean() + 30
    assert a[echo_rows, cols].mean() < a[rows, cols].mean()  # the echoes fade


def test_needle_outside_the_slice_or_the_gel_is_not_shown(phantom: PhantomSpec) -> None:
    simulator = UltrasoundSimulator(phantom, seed=4, settings=QUIET)
    plain = simulator.render(BEAM_DOWN, ON_SURFACE, True)
    tip, tail = needle_from(np.array([0.0, 0.0, -0.02]), np.radians(40))
    out_of_plane = (tip + [0, 0.005, 0], tail + [0, 0.005, 0])
    above_gel = (tip + [0, 0, 0.03], tail + [0, 0, 0.03])
    for needle in (out_of_plane, above_gel):
        np.testing.assert_array_equal(simulator.render(BEAM_DOWN, ON_SURFACE, True, needle), plain)
    in_plane = simulator.render(BEAM_DOWN, ON_SURFACE, True, (tip, tail))
    assert np.abs(in_plane.astype(float) - plain).mean() > 5


def test_needle_crossing_the_plane_is_a_dot(simulator: UltrasoundSimulator) -> None:
    crossing = (np.array([-0.008, 0.02, -0.022]), np.array([-0.008, -0.06, -0.022]))
    image = simulator.render(BEAM_DOWN, ON_SURFACE, True, crossing)
    geometry = simulator.geometry
    window = slice(int(0.015 / geometry.row_spacing), int(0.035 / geometry.row_spacing))
    rows, cols = np.nonzero(image[window, :60] > 200)
    rows += window.start
    assert rows.size > 0
    assert np.ptp(rows) * geometry.row_spacing < 0.004
    assert np.ptp(cols) * geometry.col_spacing < 0.004
    lateral, depth = geometry.pixel_to_image(rows.mean(), cols.mean())
    assert abs(lateral + 0.008) < 0.001 and abs(depth - 0.022) < 0.0015


# --- input validation ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("R", "p", "in_contact", "needle", "name"),
    [
        (np.diag([1.0, 1.0, 2.0]), ON_SURFACE, True, None, "probe_R"),
        (np.diag([1.0, 1.0, -1.0]), ON_SURFACE, True, None, "probe_R"),
        (np.eye(3)[:2], ON_SURFACE, True, None, "probe_R"),
        (np.full((3, 3), np.nan), ON_SURFACE, True, None, "probe_R"),
        (BEAM_DOWN, np.array([0.0, np.nan, 0.0]), True, None, "probe_p"),
        (BEAM_DOWN, np.zeros(2), True, None, "probe_p"),
        (BEAM_DOWN, ON_SURFACE, 1.5, None, "in_contact"),
        (BEAM_DOWN, ON_SURFACE, float("nan"), None, "in_contact"),
        (BEAM_DOWN, ON_SURFACE, "yes", None, "in_contact"),
        (BEAM_DOWN, ON_SURFACE, True, (np.zeros(2), np.ones(3)), "needle tip"),
        (BEAM_DOWN, ON_SURFACE, True, (np.zeros(3), np.full(3, np.inf)), "needle tail"),
        (BEAM_DOWN, ON_SURFACE, True, (np.zeros(3), np.zeros(3)), "needle"),
        (BEAM_DOWN, ON_SURFACE, True, (np.zeros(3),), "needle"),
    ],
)
def test_invalid_inputs_raise_naming_the_value(
    simulator: UltrasoundSimulator, R, p, in_contact, needle, name: str
) -> None:
    with pytest.raises(ValueError, match=name):
        simulator.render(R, p, in_contact, needle)
