"""The needle in a B-mode image: a bright straight line, and the shadow it casts."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_daiss.perception.config_detectors import NeedleConfig
from lerobot_daiss.perception.imaging import ImagingGeometry


@dataclass(frozen=True)
class NeedleDetection:
    """The needle as a bright straight line in the image, or its absence.

    Attributes:
        visible: a bright line at least ``min_length`` long was found.
        angle: direction from the needle's shallow end to its tip, measured from the
            +lateral axis towards +depth, radians in [0, π] (NaN if absent).
        tip_px: ``(row, col)`` of the tip (the line's deepest end), fractional pixels.
        tip: ``(lateral, depth)`` of the tip, metres.
        length: visible length of the line, metres (0 if absent).
    """

    visible: bool
    angle: float
    tip_px: tuple[float, float]
    tip: tuple[float, float]
    length: float


NEEDLE_NOT_VISIBLE = NeedleDetection(
    False, math.nan, (math.nan, math.nan), (math.nan, math.nan), 0.0
)


def detect_needle(
    image: np.ndarray, geometry: ImagingGeometry, config: NeedleConfig | None = None
) -> NeedleDetection:
    """Find the needle: the longest straight, thin, bright line in the image.

    Pixels at or above ``config.bright_level`` are grouped into connected components, each
    fitted with a line by principal components in metres (pixels are not square); the
    longest component at least ``min_length`` long and ``min_elongation`` times longer than
    wide seeds the needle. All bright pixels along that line are then gathered (joining
    pieces the speckle broke apart, across gaps up to ``max_gap``), and of the parallel
    lines there (the needle and its reverberation echoes below it) the one nearest the
    probe, within ``line_halfwidth``, is the needle. Its deeper end is the tip (needles are
    inserted from the surface). A needle crossing the plane out of it shows only as a dot
    and is not reported.
    """
    c = config or NeedleConfig()
    image = geometry.check_image(image)
    bright = (image >= c.bright_level).astype(np.uint8)
    bright = cv2.morphologyEx(bright, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    count, labels, stats, _ = cv2.connectedComponentsWithStats(bright, connectivity=8)
    rows, cols = np.nonzero(labels)
    points = np.stack(geometry.pixel_to_image(rows, cols), axis=1)
    point_labels = labels[rows, cols]
    pixel_floor = min(geometry.row_spacing, geometry.col_spacing) ** 2 / 12
    seed, seed_length = None, 0.0
    for index in range(1, count):
        if stats[index, cv2.CC_STAT_AREA] < 3:
            continue
        centre, direction, along, across = _fit_line(points[point_labels == index])
        length = float(np.ptp(along))
        elongation = float(np.sqrt(np.var(along) / (np.var(across) + pixel_floor)))
        if length >= c.min_length and elongation >= c.min_elongation and length > seed_length:
            seed, seed_length = (centre, direction), length
    if seed is None:
        return NEEDLE_NOT_VISIBLE

    centre, direction = seed
    normal = np.array([-direction[1], direction[0]])
    offsets = points - centre
    near_line = np.abs(offsets @ normal) <= 4 * c.line_halfwidth
    on_line = points[_contiguous_run(offsets @ direction, near_line, c.max_gap)]
    centre, direction, along, across = _fit_line(on_line)
    if direction[1] < 0 or (direction[1] == 0 and direction[0] < 0):
        direction, along = -direction, -along
    towards_probe = -across if direction[0] >= 0 else across
    needle_line = towards_probe >= np.percentile(towards_probe, 90) - c.line_halfwidth
    tip_lateral, tip_depth = centre + along[needle_line].max() * direction
    tip_row, tip_col = geometry.image_to_pixel(tip_lateral, tip_depth)
    return NeedleDetection(
        visible=True,
        angle=float(np.arctan2(direction[1], direction[0])),
        tip_px=(float(tip_row), float(tip_col)),
        tip=(float(tip_lateral), float(tip_depth)),
        length=float(np.ptp(along[needle_line])),
    )


def needle_shadow_mask(
    needle: NeedleDetection, geometry: ImagingGeometry, margin: float
) -> np.ndarray:
    """Pixels (bool, (H, W)) on a detected needle's line or in its acoustic shadow.

    The line runs from the tip back ``needle.length`` along ``needle.angle``; the shadow is
    every pixel below it in the beam lines (columns) it crosses. ``margin`` (m) widens
    both, for the point-spread function and the needle's width. All False if the needle
    is not visible.
    """
    if not needle.visible:
        return np.zeros(geometry.shape, bool)
    tip = np.asarray(needle.tip)
    shallow = tip - needle.length * np.array([np.cos(needle.angle), np.sin(needle.angle)])
    laterals, depths = geometry.laterals(), geometry.depths()
    span = (laterals >= min(tip[0], shallow[0]) - margin) & (
        laterals <= max(tip[0], shallow[0]) + margin
    )
    if abs(tip[0] - shallow[0]) > 1e-9:
        slope = (tip[1] - shallow[1]) / (tip[0] - shallow[0])
        lateral = np.clip(laterals, min(tip[0], shallow[0]), max(tip[0], shallow[0]))
        line_depth = shallow[1] + slope * (lateral - shallow[0])
    else:  # a vertical needle: its shallow end starts the shadow
        line_depth = np.full(laterals.shape, min(tip[1], shallow[1]))
    return span[None, :] & (depths[:, None] >= line_depth[None, :] - margin)


def _contiguous_run(along: np.ndarray, near: np.ndarray, max_gap: float) -> np.ndarray:
    """Mask of the ``near`` points forming the gap-free run (gaps ≤ ``max_gap`` metres
    along the line) that contains the line's centre (``along`` = 0)."""
    candidates = np.nonzero(near)[0]
    order = candidates[np.argsort(along[candidates])]
    positions = along[order]
    breaks = np.nonzero(np.diff(positions) > max_gap)[0]
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks + 1, [positions.size]])
    run = np.searchsorted(positions[starts], 0.0, side="right") - 1
    mask = np.zeros(along.shape, bool)
    mask[order[starts[max(run, 0)] : ends[max(run, 0)]]] = True
    return mask


def _fit_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Principal-axis line through points (N, 2): centre, unit direction, and each point's
    coordinate along the line and across it (normal = direction rotated +90°)."""
    centre = points.mean(axis=0)
    _, eigenvectors = np.linalg.eigh(np.cov((points - centre).T))
    direction = eigenvectors[:, 1]
    offsets = points - centre
    normal = np.array([-direction[1], direction[0]])
    return centre, direction, offsets @ direction, offsets @ normal
