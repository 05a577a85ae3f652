"""Ultrasound image analysis: what a B-mode image shows (contact, the target, the needle).

It reads images only, so the same code runs on the simulated and the real ultrasound
stream; `lerobot_daiss.procedure_monitor` feeds its features to the planner and the phase
tracker. Modules: `imaging` (pixel ↔ metre ↔ probe-frame mapping), `config_detectors`
(the thresholds), `contact`, `needle`, `target` (one detector each) and
`ultrasound_features` (all of one frame).
"""

from lerobot_daiss.perception.config_detectors import (
    ContactConfig,
    DetectorConfig,
    NeedleConfig,
    TargetConfig,
)
from lerobot_daiss.perception.contact import ContactEstimate, detect_contact
from lerobot_daiss.perception.imaging import (
    ImagingGeometry,
    check_probe_pose,
    frame_point_to_image,
    image_point_to_frame,
)
from lerobot_daiss.perception.needle import (
    NEEDLE_NOT_VISIBLE,
    NeedleDetection,
    detect_needle,
    needle_shadow_mask,
)
from lerobot_daiss.perception.target import TARGET_NOT_VISIBLE, TargetDetection, detect_target
from lerobot_daiss.perception.ultrasound_features import UltrasoundFeatures, extract_features

__all__ = [
    "NEEDLE_NOT_VISIBLE",
    "TARGET_NOT_VISIBLE",
    "ContactConfig",
    "ContactEstimate",
    "DetectorConfig",
    "ImagingGeometry",
    "NeedleConfig",
    "NeedleDetection",
    "TargetConfig",
    "TargetDetection",
    "UltrasoundFeatures",
    "check_probe_pose",
    "detect_contact",
    "detect_needle",
    "detect_target",
    "extract_features",
    "frame_point_to_image",
    "image_point_to_frame",
    "needle_shadow_mask",
]
