"""Imaging geometry of a linear-array B-mode image and the image ↔ probe-frame mapping.

**Probe tool-tip frame**: origin at the centre of the transducer face; +z along the beam
(into tissue), +x along the array (lateral), +y elevation (normal of the imaging plane).
**Image**: rows are depth from 0 (the face) to ``max_depth``; columns are lateral from
``-lateral_width / 2`` (column 0) to ``+lateral_width / 2``. A point of the image is
``(lateral, depth)`` in metres, i.e. the tool-tip-frame point ``(lateral, 0, depth)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_daiss.geometry.transform import as_position, check_rotation


def check_probe_pose(probe_R: np.ndarray, probe_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate a tool-tip pose; returns ``(R, p)`` as float64 arrays (3, 3) and (3,).

    Raises ValueError naming the offending value: wrong shape, NaN/inf, or a matrix that
    is not a proper rotation (`check_rotation`).
    """
    return check_rotation(probe_R, "probe_R"), as_position(probe_p, "probe_p")


@dataclass(frozen=True)
class ImagingGeometry:
    """Pixel ↔ metre mapping of a linear-array B-mode image (the one place it is defined).

    Attributes:
        height_px: image rows (depth samples).
        width_px: image columns (lateral samples).
        lateral_width: aperture width, metres (columns span ±lateral_width / 2).
        max_depth: imaging depth, metres (rows span 0 … max_depth).

    Pixel ``(row, col)`` covers the cell whose centre is at
    ``lateral = -lateral_width/2 + (col + 0.5) * col_spacing`` and
    ``depth = (row + 0.5) * row_spacing``.
    """

    height_px: int = 128
    width_px: int = 128
    lateral_width: float = 0.040
    max_depth: float = 0.060

    def __post_init__(self) -> None:
        if not (isinstance(self.height_px, int) and self.height_px > 1):
            raise ValueError(f"height_px must be an int > 1, got {self.height_px!r}")
        if not (isinstance(self.width_px, int) and self.width_px > 1):
            raise ValueError(f"width_px must be an int > 1, got {self.width_px!r}")
        if not (np.isfinite(self.lateral_width) and self.lateral_width > 0):
            raise ValueError(f"lateral_width must be positive metres, got {self.lateral_width}")
        if not (np.isfinite(self.max_depth) and self.max_depth > 0):
            raise ValueError(f"max_depth must be positive metres, got {self.max_depth}")

    @property
    def shape(self) -> tuple[int, int]:
        """``(height_px, width_px)``."""
        return (self.height_px, self.width_px)

    @property
    def row_spacing(self) -> float:
        """Depth covered by one row, metres."""
        return self.max_depth / self.height_px

    @property
    def col_spacing(self) -> float:
        """Lateral distance covered by one column, metres."""
        return self.lateral_width / self.width_px

    def depths(self) -> np.ndarray:
        """Depth of every row's centre, metres (height_px,)."""
        return (np.arange(self.height_px) + 0.5) * self.row_spacing

    def laterals(self) -> np.ndarray:
        """Lateral position of every column's centre, metres (width_px,)."""
        return (np.arange(self.width_px) + 0.5) * self.col_spacing - self.lateral_width / 2

    def pixel_to_image(self, row: np.ndarray, col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fractional pixel coordinates → ``(lateral, depth)``, metres."""
        lateral = (np.asarray(col, dtype=float) + 0.5) * self.col_spacing - self.lateral_width / 2
        depth = (np.asarray(row, dtype=float) + 0.5) * self.row_spacing
        return lateral, depth

    def image_to_pixel(
        self, lateral: np.ndarray, depth: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(lateral, depth)`` in metres → fractional ``(row, col)``."""
        col = (np.asarray(lateral, dtype=float) + self.lateral_width / 2) / self.col_spacing - 0.5
        row = np.asarray(depth, dtype=float) / self.row_spacing - 0.5
        return row, col

    def check_image(self, image: np.ndarray) -> np.ndarray:
        """Validate a grey image of this geometry's shape; returns it as uint8 (H, W)."""
        image = np.asarray(image)
        if image.shape != self.shape:
            raise ValueError(f"image must have shape {self.shape}, got {image.shape}")
        if image.dtype != np.uint8:
            raise ValueError(f"image must be uint8, got {image.dtype}")
        return image


def image_point_to_frame(
    lateral: float | np.ndarray,
    depth: float | np.ndarray,
    probe_R: np.ndarray,
    probe_p: np.ndarray,
) -> np.ndarray:
    """Image point(s) ``(lateral, depth)`` (metres) → points (..., 3) in the pose's frame.

    ``probe_R, probe_p`` is the probe tool-tip pose in any frame (phantom, FR3 base, …);
    the result is in that same frame: ``p + R @ (lateral, 0, depth)``.
    """
    R, p = check_probe_pose(probe_R, probe_p)
    lateral = np.asarray(lateral, dtype=float)[..., None]
    depth = np.asarray(depth, dtype=float)[..., None]
    return p + lateral * R[:, 0] + depth * R[:, 2]


def frame_point_to_image(
    points: np.ndarray, probe_R: np.ndarray, probe_p: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (..., 3) in the pose's frame → ``(lateral, elevation, depth)``, metres.

    ``elevation`` is the signed distance from the imaging plane (tool-tip +y).
    """
    R, p = check_probe_pose(probe_R, probe_p)
    points = np.asarray(points, dtype=float)
    if points.ndim == 0 or points.shape[-1] != 3:
        raise ValueError(f"points must have shape (..., 3), got {points.shape}")
    local = (points - p) @ R
    return local[..., 0], local[..., 1], local[..., 2]
