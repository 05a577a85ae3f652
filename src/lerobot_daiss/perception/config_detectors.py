"""Thresholds of the ultrasound image detectors, one dataclass per detector.

Reachable from the command line through the procedure monitor's settings
(`MonitorConfig.detector`), e.g. ``--env.sim.monitor.detector.target.dark_fraction=0.7``,
``--robot.sim.simulation.monitor.detector.*`` or ``--robot.franka.monitor.detector.*``.
The defaults are the settings the evaluations ran with. Grey levels are of the 8-bit
B-mode image (0–255); relative levels are fractions of the tissue's grey level at the same
depth; lengths are metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields


def _check_positive(config) -> None:
    """Every field of a detector config is a positive finite number."""
    for f in fields(config):
        value = getattr(config, f.name)
        if isinstance(value, bool) or not (
            isinstance(value, int | float) and math.isfinite(value) and value > 0
        ):
            raise ValueError(
                f"{type(config).__name__}.{f.name} must be a positive number, got {value!r}"
            )


def _check_share(config, *names: str) -> None:
    for name in names:
        if getattr(config, name) > 1.0:
            raise ValueError(
                f"{type(config).__name__}.{name} is a share in (0, 1], got {getattr(config, name)}"
            )


@dataclass
class ContactConfig:
    """`detect_contact`: which beam lines (columns) of the near field show coupled tissue."""

    dark_level: float = 25.0
    """Grey level a column's near-field mean must exceed."""
    texture_level: float = 4.0
    """Mean absolute lateral grey difference a column must exceed (speckle texture; the
    uniform ring-down bands of an uncoupled probe have none)."""
    min_coverage: float = 0.5
    """Share of the columns that must show tissue for contact, (0, 1]."""

    def __post_init__(self) -> None:
        _check_positive(self)
        _check_share(self, "min_coverage")


@dataclass
class TargetConfig:
    """`detect_target`: the hypoechoic lesion as a round blob, dark but not anechoic."""

    min_radius: float = 0.7e-3
    """Smallest equivalent radius of a candidate blob (m)."""
    max_radius: float = 7.0e-3
    """Largest equivalent radius of a candidate blob (m)."""
    dark_fraction: float = 0.75
    """Relative level below which the smoothed image counts as dark."""
    anechoic_fraction: float = 0.15
    """Relative level below which a raw pixel counts as echo-free (fluid, shadow)."""
    anechoic_core_share: float = 0.75
    """Share of a blob's core that, echo-free, makes it anechoic and not a lesion."""
    null_level: float = 0.25
    """Relative level of a speckle null; the segmentation image is limited to
    [``null_level``, 1] before smoothing."""
    max_null_share: float = 0.5
    """Largest share of a blob's pixels that may be speckle nulls."""
    smoothing: float = 0.35e-3
    """Gaussian smoothing of the limited relative image (m)."""
    speckle_cell: float = 0.6e-6
    """Area of one independent speckle cell (m²)."""
    contrast_floor: float = 0.25
    """Contrast (relative level) a blob must have against its surround, for many cells."""
    contrast_per_cell: float = 0.6
    """Extra contrast required, divided by sqrt(speckle cells the blob covers)."""
    opening_radius: float = 0.5e-3
    """Morphological opening of the dark mask (m): cuts thin bridges between a lesion
    and dark speckle."""
    surround_width: float = 1.0e-3
    """Width of the ring around a blob whose grey level the blob must contrast with (m)."""
    shadow_margin: float = 1.0e-3
    """Margin around a needle's line and shadow within which blobs are not trusted (m)."""
    max_shadowed_share: float = 0.25
    """Largest share of a blob's pixels that may lie on the needle or in its shadow."""
    level_smoothing: float = 0.5e-3
    """Gaussian smoothing of the image the tissue level and no-signal mask come from (m)."""
    tissue_floor: float = 20.0
    """Grey level below which a smoothed pixel is no signal (shadow, fluid, outside)."""
    min_confidence: float = 0.5
    """Confidence (darkness × roundness, [0, 1]) at which the best blob is visible."""

    def __post_init__(self) -> None:
        _check_positive(self)
        _check_share(
            self, "anechoic_core_share", "max_null_share", "max_shadowed_share", "min_confidence"
        )
        if self.min_radius >= self.max_radius:
            raise ValueError(
                f"TargetConfig.min_radius ({self.min_radius} m) must be below "
                f"max_radius ({self.max_radius} m)"
            )


@dataclass
class NeedleConfig:
    """`detect_needle`: the needle as the longest straight, thin, bright line."""

    bright_level: float = 190.0
    """Grey level at or above which a pixel is bright."""
    min_length: float = 5.0e-3
    """Shortest visible line reported as the needle (m)."""
    min_elongation: float = 3.0
    """Smallest length-to-width ratio of a bright component that seeds the needle."""
    line_halfwidth: float = 0.6e-3
    """Half width of the needle's line, which sets it apart from its reverberations (m)."""
    max_gap: float = 2.0e-3
    """Longest gap along the line between bright pieces of the one needle (m)."""

    def __post_init__(self) -> None:
        _check_positive(self)


@dataclass
class DetectorConfig:
    """All detector thresholds, one group per detector (``detector.contact.*`` etc.)."""

    contact: ContactConfig = field(default_factory=ContactConfig)
    target: TargetConfig = field(default_factory=TargetConfig)
    needle: NeedleConfig = field(default_factory=NeedleConfig)
