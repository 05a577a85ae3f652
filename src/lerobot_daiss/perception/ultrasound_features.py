"""All features of one B-mode frame: contact, then the needle, then the target beside it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_daiss.perception.config_detectors import DetectorConfig
from lerobot_daiss.perception.contact import ContactEstimate, detect_contact
from lerobot_daiss.perception.imaging import ImagingGeometry
from lerobot_daiss.perception.needle import NEEDLE_NOT_VISIBLE, NeedleDetection, detect_needle
from lerobot_daiss.perception.target import TARGET_NOT_VISIBLE, TargetDetection, detect_target


@dataclass(frozen=True)
class UltrasoundFeatures:
    """All features of one frame (target and needle are absent without contact)."""

    contact: ContactEstimate
    target: TargetDetection
    needle: NeedleDetection


def extract_features(
    image: np.ndarray, geometry: ImagingGeometry, config: DetectorConfig | None = None
) -> UltrasoundFeatures:
    """Contact, target and needle of one frame (``uint8 (H, W)``) with ``config``'s
    thresholds (default `DetectorConfig`); the target detector is given the needle, so its
    line and shadow are not taken for the lesion."""
    c = config or DetectorConfig()
    contact = detect_contact(image, geometry, c.contact)
    if not contact.in_contact:
        return UltrasoundFeatures(contact, TARGET_NOT_VISIBLE, NEEDLE_NOT_VISIBLE)
    needle = detect_needle(image, geometry, c.needle)
    return UltrasoundFeatures(contact, detect_target(image, geometry, c.target, needle), needle)
