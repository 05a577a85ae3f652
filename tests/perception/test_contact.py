"""Probe–tissue contact detection."""

from __future__ import annotations

import numpy as np
import pytest
from bmode_images import BEAM_DOWN, GEOMETRY, textured

from lerobot_daiss.perception import ContactConfig, detect_contact
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.sim.ultrasound import UltrasoundSimulator


def test_black_image_is_no_contact() -> None:
    contact = detect_contact(np.zeros((128, 128), np.uint8), GEOMETRY)
    assert not contact.in_contact and contact.coverage == 0.0


def test_simulated_tissue_is_contact() -> None:
    image = UltrasoundSimulator(PhantomSpec(), seed=0).render(BEAM_DOWN, np.zeros(3), True)
    contact = detect_contact(image, GEOMETRY)
    # Pressed on the phantom's centre, the near field (5–50 % of the 60 mm depth) is gel
    # and tissue across the whole aperture: every column's mean is 92–120 grey (> 25) and
    # its lateral speckle difference ≥ 6 (> 4), so all 128 columns count.
    assert contact.in_contact and contact.coverage == 1.0


def test_contact_coverage_counts_coupled_columns() -> None:
    image = np.clip(textured(np.random.default_rng(1)), 0, 255).astype(np.uint8)
    image[:, :80] = 0
    contact = detect_contact(image, GEOMETRY)
    # Exactly the 48 textured columns: the zeroed ones have mean 0 (≤ dark_level 25). A
    # textured column's near-field mean is 110 grey less the log-Rayleigh bias (−1.5 dB ·
    # 255/60 = −6) ± 24/√58 (pixel sd 5.6 dB · 255/60 over 58 rows): 104 ± 3.6, 22 sd
    # above 25; its mean lateral |Δ| is 14 ± 2, 5 sd above texture_level 4 (column 80's is
    # its step from the black column 79).
    assert contact.coverage == 48 / 128
    assert not contact.in_contact
    assert detect_contact(image, GEOMETRY, ContactConfig(min_coverage=0.3)).in_contact


def test_uniform_bright_bands_without_speckle_are_no_contact() -> None:
    """Ring-down of an uncoupled probe: horizontal bands, no lateral texture."""
    bands = (120 + 60 * np.sin(np.arange(128) / 3.0))[:, None] * np.ones((1, 128))
    assert not detect_contact(bands.astype(np.uint8), GEOMETRY).in_contact


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"min_coverage": 1.5}, r"min_coverage is a share in \(0, 1\]"),
        ({"dark_level": -1.0}, "dark_level must be a positive number"),
        ({"texture_level": float("nan")}, "texture_level must be a positive number"),
    ],
)
def test_contact_config_rejects_unusable_thresholds(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ContactConfig(**kwargs)
