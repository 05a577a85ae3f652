"""Imaging geometry and the image ↔ probe-frame mapping."""

from __future__ import annotations

import numpy as np
import pytest
from bmode_images import BEAM_DOWN, GEOMETRY
from scipy.spatial.transform import Rotation

from lerobot_daiss.perception import (
    ImagingGeometry,
    check_probe_pose,
    frame_point_to_image,
    image_point_to_frame,
)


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
