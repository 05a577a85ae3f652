"""Shared test inputs for the ultrasound image detectors: probe poses and speckle images."""

from __future__ import annotations

import cv2
import numpy as np

from lerobot_daiss.perception import ImagingGeometry

BEAM_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
"""Probe pointing straight down: array along +x, elevation along -y, beam along -z."""
GEOMETRY = ImagingGeometry()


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
