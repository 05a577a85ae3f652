"""Probe–tissue contact from a B-mode image: coupled tissue rather than a dark frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_daiss.perception.config_detectors import ContactConfig
from lerobot_daiss.perception.imaging import ImagingGeometry


@dataclass(frozen=True)
class ContactEstimate:
    """Whether the image shows coupled tissue (probe pressed on it) rather than a dark frame.

    Attributes:
        in_contact: enough of the aperture shows textured tissue.
        coverage: fraction of image columns (beam lines) that show tissue, [0, 1].
        mean_intensity: mean grey level (0–255) of the near field (upper half).
    """

    in_contact: bool
    coverage: float
    mean_intensity: float


def detect_contact(
    image: np.ndarray, geometry: ImagingGeometry, config: ContactConfig | None = None
) -> ContactEstimate:
    """Tissue contact from the near field (5–50 % of the depth) of a B-mode image.

    A column shows tissue if its mean grey level exceeds ``config.dark_level`` and it has
    speckle texture (mean absolute lateral grey difference above ``config.texture_level``;
    this rejects the uniform horizontal ring-down bands of an uncoupled probe). Contact
    needs ``config.min_coverage`` of the columns.
    """
    c = config or ContactConfig()
    image = geometry.check_image(image)
    near_field = image[geometry.height_px // 20 : geometry.height_px // 2].astype(np.float32)
    column_mean = near_field.mean(axis=0)
    lateral_difference = np.abs(np.diff(near_field, axis=1)).mean(axis=0)
    texture = np.concatenate([lateral_difference[:1], lateral_difference])
    coverage = float(np.mean((column_mean > c.dark_level) & (texture > c.texture_level)))
    return ContactEstimate(coverage >= c.min_coverage, coverage, float(near_field.mean()))
