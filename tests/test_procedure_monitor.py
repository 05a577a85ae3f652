"""ProcedureMonitor: its settings, as LeRobot's CLIs parse them, reach the image detectors."""

import draccus
import numpy as np
import pytest

from lerobot_daiss.geometry import Pose
from lerobot_daiss.perception import DetectorConfig, ImagingGeometry, UltrasoundFeatures
from lerobot_daiss.procedure_monitor import MonitorConfig, ProcedureMonitor

DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def half_coupled_frame() -> np.ndarray:
    """Textured tissue on the right 40 % of the aperture, nothing on the left."""
    image = np.random.default_rng(0).integers(60, 160, size=(128, 128), dtype=np.uint8)
    image[:, :77] = 0
    return image


def features_seen(config: MonitorConfig) -> UltrasoundFeatures:
    """The ultrasound features one monitor update takes from `half_coupled_frame`."""
    monitor = ProcedureMonitor(ImagingGeometry(), config)
    monitor.reset(np.array([0.5, 0.0, 0.05]), 0.1, np.eye(4))
    probe = Pose(np.array([0.5, 0.0, 0.1]), DOWN)
    needle = Pose(np.array([0.3, 0.2, 0.3]), DOWN)
    joints = np.zeros(7)
    return monitor.update(half_coupled_frame(), probe, needle, joints, joints, 1 / 15).ultrasound


def test_detector_flags_parse_into_the_monitor_config():
    config = draccus.parse(
        MonitorConfig,
        args=["--detector.contact.min_coverage=0.3", "--detector.target.dark_fraction=0.7"],
    )
    assert config.detector.contact.min_coverage == 0.3
    assert config.detector.target.dark_fraction == 0.7
    assert config.detector.needle == DetectorConfig().needle
    with pytest.raises(draccus.utils.ParsingError):
        draccus.parse(MonitorConfig, args=["--detector.contact.min_coverage=2"])


def test_the_monitor_detects_with_its_configured_thresholds():
    assert not features_seen(MonitorConfig()).contact.in_contact  # 40 % < 50 % of the columns
    lenient = draccus.parse(MonitorConfig, args=["--detector.contact.min_coverage=0.3"])
    assert features_seen(lenient).contact.in_contact
