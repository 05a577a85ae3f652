"""The view's geometry helpers: the imaging quad's texture mapping and size, capsule poses,
the clearance colours and the training config's phase loss weights."""

from pathlib import Path

import numpy as np
import pytest

from lerobot_daiss.clinician.scripted_clinician import nominal_fr3_T_panda
from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.viz.dataset_viz import phase_loss_weights
from lerobot_daiss.viz.frame_logger import (
    BLOCKED_COLOR,
    CLEAR_COLOR,
    QUAD_TEXTURE_MAX_PIXELS,
    clearance_color,
    quad_texture,
)
from lerobot_daiss.viz.scene import SceneGeometry, capsule_poses

PROBE = Pose(np.array([0.5, 0.0, 0.1]), np.array([0.0, 1.0, 0.0, 0.0]))
NEEDLE = Pose(np.array([0.45, 0.0, 0.2]), np.array([1.0, 0.0, 0.0, 0.0]))
TRAIN_CONFIG = Path(__file__).parents[2] / "configs" / "train_phase_act.yaml"


@pytest.mark.parametrize("shape", [(128, 128), (96, 160)])
def test_each_quad_corner_shows_the_pixel_at_that_point_of_the_image(shape):
    scene = SceneGeometry.for_recording(PROBE, NEEDLE, shape)
    corners, texcoords = scene.imaging_quad()
    geometry = scene.imaging
    # The texel under each corner (image rows go down the texture: v grows with depth) …
    texel_col = texcoords[:, 0] * geometry.width_px - 0.5
    texel_row = texcoords[:, 1] * geometry.height_px - 0.5
    # … is the pixel whose centre ImagingGeometry puts at that corner's (lateral, depth).
    row, col = geometry.image_to_pixel(corners[:, 0], corners[:, 2])
    np.testing.assert_allclose(texel_row, row, atol=1e-9)
    np.testing.assert_allclose(texel_col, col, atol=1e-9)
    np.testing.assert_allclose(corners[:, 1], 0.0)  # in the imaging plane (probe y = 0)
    np.testing.assert_allclose(sorted(set(row.round(9))), [0, geometry.height_px - 1])


@pytest.mark.parametrize(
    ("shape", "texture_shape"),
    [((128, 128), (64, 64)), ((480, 640), (55, 73)), ((48, 64), (48, 64))],
)
def test_quad_texture_is_grey_within_the_bound_with_the_images_aspect(shape, texture_shape):
    image = np.random.default_rng(0).integers(0, 256, (*shape, 3), dtype=np.uint8)
    texture = quad_texture(image)
    assert texture.shape == texture_shape and texture.dtype == np.uint8
    assert texture.size <= QUAD_TEXTURE_MAX_PIXELS
    # The mean grey level is the image's mean luminance (area averaging).
    assert texture.mean() == pytest.approx((image @ [0.299, 0.587, 0.114]).mean(), abs=0.5)


def test_scene_uses_the_nominal_base_to_base_transform_unless_given_one():
    assert np.array_equal(
        SceneGeometry.for_recording(PROBE, NEEDLE, (64, 64)).fr3_T_panda, nominal_fr3_T_panda()
    )
    shifted = nominal_fr3_T_panda()
    shifted[:3, 3] += [0.01, -0.02, 0.0]
    scene = SceneGeometry.for_recording(PROBE, NEEDLE, (64, 64), fr3_T_panda=shifted)
    np.testing.assert_allclose(
        scene.needle_in_fr3(NEEDLE).position, NEEDLE.in_frame(shifted).position
    )


def test_capsule_poses_turn_plus_z_onto_each_segment():
    rng = np.random.default_rng(0)
    starts = rng.normal(size=(50, 3))
    axes = np.concatenate(
        [rng.normal(size=(46, 3)), [[0, 0, 1], [0, 0, -1], [0, 0, -2], [1, 0, 0]]]
    )
    segments = np.stack([starts, starts + axes], axis=1)
    start, quats, lengths = capsule_poses(segments)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0)
    ends = start + quaternion.to_matrix(quats)[:, :, 2] * lengths[:, None]
    np.testing.assert_allclose(start, segments[:, 0])
    np.testing.assert_allclose(ends, segments[:, 1], atol=1e-12)


def test_clearance_colours_red_when_blocked_and_green_when_clear():
    assert np.array_equal(clearance_color(-0.001, 0.05), BLOCKED_COLOR)
    assert np.array_equal(clearance_color(0.08, 0.05), CLEAR_COLOR)
    middle = clearance_color(0.025, 0.05).astype(int)
    assert BLOCKED_COLOR[0] > middle[0] > CLEAR_COLOR[0]


def test_phase_loss_weights_come_from_the_training_config(tmp_path):
    assert phase_loss_weights(TRAIN_CONFIG) == [1.0, 2.0, 1.0, 2.0]
    act = tmp_path / "train_act.yaml"
    act.write_text("policy:\n  type: act\n")
    with pytest.raises(ValueError, match="not 'phase_act'"):
        phase_loss_weights(act)
