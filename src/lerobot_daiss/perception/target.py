"""The hypoechoic target (lesion) in a B-mode image: a round blob, dark but not anechoic."""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_daiss.perception.config_detectors import TargetConfig
from lerobot_daiss.perception.imaging import ImagingGeometry, image_point_to_frame
from lerobot_daiss.perception.needle import NeedleDetection, needle_shadow_mask


@dataclass(frozen=True)
class TargetDetection:
    """The hypoechoic target (lesion) in the image, or its absence.

    Attributes:
        visible: a lesion-like dark blob was found (``confidence >= min_confidence``).
        confidence: [0, 1]; darkness (against the tissue and its surround) × roundness of
            the best blob.
        centroid_px: ``(row, col)`` of the blob's centroid, fractional pixels (NaN if absent).
        centroid: ``(lateral, depth)`` of the centroid in the image, metres (NaN if absent).
        radius: equivalent radius of the blob's dark interior, metres (NaN if absent).
    """

    visible: bool
    confidence: float
    centroid_px: tuple[float, float]
    centroid: tuple[float, float]
    radius: float

    def position_in_frame(self, probe_R: np.ndarray, probe_p: np.ndarray) -> np.ndarray:
        """The centroid as a 3-D point (3,) in the frame of the probe tool-tip pose given."""
        return image_point_to_frame(self.centroid[0], self.centroid[1], probe_R, probe_p)


TARGET_NOT_VISIBLE = TargetDetection(
    False, 0.0, (math.nan, math.nan), (math.nan, math.nan), math.nan
)


def detect_target(
    image: np.ndarray,
    geometry: ImagingGeometry,
    config: TargetConfig | None = None,
    needle: NeedleDetection | None = None,
) -> TargetDetection:
    """Find the hypoechoic target: a round blob, darker than the tissue but not anechoic.

    Thresholds are ``config``'s fields (`TargetConfig`). The image is divided by the
    tissue's median grey level at each depth (TGC and attenuation vary with depth), taken
    from the image smoothed by ``level_smoothing`` where it is above ``tissue_floor``. For
    the segmentation this relative image is limited to [``null_level``, 1] and smoothed
    (Gaussian, ``smoothing`` metres): a bright capsule or specular echo next to a small
    lesion then cannot bleed into it, nor a few speckle nulls (near-black pixels of fully
    developed speckle) make tissue look dark. Pixels below ``dark_fraction``, after a
    morphological opening (``opening_radius``), form candidate blobs (connected
    components) with an equivalent radius in [``min_radius``, ``max_radius``].
    Dropped are blobs touching the image border (cut off: their centroid would be biased),
    blobs whose core is mostly (``anechoic_core_share``) below ``anechoic_fraction`` in the
    raw image (speckle-free fluid, a vessel, or shadow), and blobs with more than
    ``max_null_share`` of their pixels below ``null_level`` (a cluster of speckle nulls: a
    lesion's weak scatterers keep most of its pixels grey).
    A blob's confidence is its darkness times its roundness (axis ratio in metres). The
    darkness needs the blob's mean below ``dark_fraction`` and its contrast (the raw mean of
    the ``surround_width`` ring around it minus the blob's limited mean) above a
    scale-adaptive floor, ``contrast_floor + contrast_per_cell / sqrt(n)``, with ``n`` the
    number of speckle cells (``speckle_cell`` m² each) the blob covers: a small blob
    averages few independent speckle cells, so it must stand out more to count as a lesion.
    With a visible ``needle`` (`detect_needle` on the same image), blobs lying mostly (over
    ``max_shadowed_share`` of their pixels) on the needle's line or in its acoustic shadow
    (the beam lines below it, widened by ``shadow_margin``) are dropped too: there a dark
    patch is the shadow, not tissue.
    The most confident blob wins, visible if its confidence is ≥ ``min_confidence``. Its
    radius is where the radial grey profile around the centroid climbs halfway back to the
    tissue level: the dark interior, so a bright rim is not included.
    """
    c = config or TargetConfig()
    image = geometry.check_image(image)
    smooth = cv2.GaussianBlur(
        image.astype(np.float32),
        (0, 0),
        sigmaX=c.level_smoothing / geometry.col_spacing,
        sigmaY=c.level_smoothing / geometry.row_spacing,
    )
    tissue = smooth > c.tissue_floor
    if np.count_nonzero(tissue) < smooth.size // 10:
        return TARGET_NOT_VISIBLE
    tissue_level = _tissue_level_by_depth(smooth, tissue, geometry, c.tissue_floor)
    raw_relative = (image / tissue_level).astype(np.float32)
    limited = np.clip(raw_relative, c.null_level, 1.0)
    relative_image = cv2.GaussianBlur(
        limited,
        (0, 0),
        sigmaX=c.smoothing / geometry.col_spacing,
        sigmaY=c.smoothing / geometry.row_spacing,
    )
    opening = _ellipse_kernel(geometry, c.opening_radius)
    dark = cv2.morphologyEx(
        (relative_image < c.dark_fraction).astype(np.uint8), cv2.MORPH_OPEN, opening
    )
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(dark, connectivity=8)
    shadowed = None if needle is None else needle_shadow_mask(needle, geometry, c.shadow_margin)

    pixel_area = geometry.row_spacing * geometry.col_spacing
    min_area = np.pi * c.min_radius**2 / pixel_area
    max_area = np.pi * c.max_radius**2 / pixel_area
    height, width = geometry.shape
    ring_kernel = _ellipse_kernel(geometry, c.surround_width)
    pad = ring_kernel.shape[1] // 2 + 1, ring_kernel.shape[0] // 2 + 1
    best, best_confidence, best_area = 0, 0.0, 0
    for index in range(1, count):
        left, top, box_width, box_height, area = stats[index]
        touches_border = (
            left == 0 or top == 0 or left + box_width == width or top + box_height == height
        )
        if touches_border or not min_area <= area <= max_area:
            continue
        box = _padded_box(stats[index], pad, geometry.shape)
        mask = labels[box] == index
        raw = raw_relative[box]
        if _is_anechoic(raw, mask, opening, c.anechoic_fraction, c.anechoic_core_share):
            continue
        if np.mean(raw[mask] < c.null_level) > c.max_null_share:
            continue
        if shadowed is not None and np.mean(shadowed[box][mask]) > c.max_shadowed_share:
            continue
        relative = float(relative_image[box][mask].mean())
        surround = cv2.dilate(mask.astype(np.uint8), ring_kernel) > 0
        surround &= ~mask
        contrast = float(raw[surround].mean()) - float(limited[box][mask].mean())
        cells = area * pixel_area / c.speckle_cell
        required = c.contrast_floor + c.contrast_per_cell / np.sqrt(cells)
        darkness = np.clip((c.dark_fraction - 0.05 - relative) / 0.1, 0.0, 1.0)
        darkness *= np.clip((contrast - required) / 0.1 + 1.0, 0.0, 1.0)
        rows, cols = np.nonzero(mask)
        points = np.stack([cols * geometry.col_spacing, rows * geometry.row_spacing])
        eigenvalues = np.linalg.eigvalsh(np.cov(points) + np.eye(2) * pixel_area / 12)
        aspect = float(np.sqrt(eigenvalues[1] / eigenvalues[0]))
        roundness = np.clip((2.2 - aspect) / 0.8, 0.0, 1.0)
        confidence = float(darkness * roundness)
        if (confidence, area) > (best_confidence, best_area):  # ties: the larger blob
            best, best_confidence, best_area = index, confidence, area
    if best == 0:
        return TARGET_NOT_VISIBLE
    col, row = (float(v) for v in centroids[best])
    lateral, depth = geometry.pixel_to_image(row, col)
    radius = _edge_radius(raw_relative, geometry, (row, col), c.max_radius)
    return TargetDetection(
        visible=best_confidence >= c.min_confidence,
        confidence=best_confidence,
        centroid_px=(row, col),
        centroid=(float(lateral), float(depth)),
        radius=radius,
    )


def _is_anechoic(
    raw_relative: np.ndarray,
    mask: np.ndarray,
    erosion: np.ndarray,
    echo_free_level: float,
    core_share: float,
) -> bool:
    """Whether more than ``core_share`` of a blob's core (the mask eroded, or the mask if
    that leaves too little) lies below ``echo_free_level``: fluid or shadow rather than a
    lesion, whose speckle keeps most of its pixels above it."""
    core = cv2.erode(mask.astype(np.uint8), erosion).astype(bool)
    if np.count_nonzero(core) < 4:
        core = mask
    return float(np.mean(raw_relative[core] < echo_free_level)) > core_share


def _padded_box(
    stats: np.ndarray, pad: tuple[int, int], shape: tuple[int, int]
) -> tuple[slice, slice]:
    """A component's bounding box (cv2 stats row) grown by ``pad`` (cols, rows), clipped."""
    left, top, box_width, box_height = (int(v) for v in stats[:4])
    return (
        slice(max(0, top - pad[1]), min(shape[0], top + box_height + pad[1])),
        slice(max(0, left - pad[0]), min(shape[1], left + box_width + pad[0])),
    )


def _ellipse_kernel(geometry: ImagingGeometry, radius: float) -> np.ndarray:
    """Elliptical structuring element of about ``radius`` metres in both image directions."""
    half_cols = max(1, round(radius / geometry.col_spacing))
    half_rows = max(1, round(radius / geometry.row_spacing))
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * half_cols + 1, 2 * half_rows + 1))


def _tissue_level_by_depth(
    smooth: np.ndarray, tissue: np.ndarray, geometry: ImagingGeometry, floor: float
) -> np.ndarray:
    """Typical tissue grey level at each depth (H, 1): the median of each row's tissue
    pixels, smoothed over 2 mm of depth (TGC and attenuation make brightness vary with
    depth; a lesion covers too little of a row to move its median), and at least the grey
    level ``floor``."""
    masked = np.where(tissue, smooth, np.nan)
    enough = tissue.sum(axis=1) >= geometry.width_px // 4
    level = np.full(geometry.height_px, np.nan)
    level[enough] = np.nanmedian(masked[enough], axis=1)
    if not enough.any():
        return np.full((geometry.height_px, 1), np.inf)
    rows = np.arange(geometry.height_px)
    level = np.interp(rows, rows[enough], level[enough])
    sigma = 2e-3 / geometry.row_spacing
    level = cv2.GaussianBlur(level[:, None], (1, 0), sigmaX=0, sigmaY=sigma)
    return np.maximum(level, floor)


def _edge_radius(
    relative_image: np.ndarray,
    geometry: ImagingGeometry,
    centre_px: tuple[float, float],
    max_radius: float,
) -> float:
    """Radius (m) where the mean relative grey level on rings (0.25 mm wide) around
    ``centre_px`` first climbs halfway from the centre's level back to the tissue level
    (1), interpolated linearly between the ring centres."""
    ring_width = 0.25e-3
    row, col = centre_px
    lateral, depth = geometry.pixel_to_image(row, col)
    reach_rows = int(np.ceil(max_radius / geometry.row_spacing))
    reach_cols = int(np.ceil(max_radius / geometry.col_spacing))
    top, left = max(0, int(row) - reach_rows), max(0, int(col) - reach_cols)
    window = relative_image[top : int(row) + reach_rows + 1, left : int(col) + reach_cols + 1]
    window_laterals, window_depths = geometry.pixel_to_image(
        np.arange(top, top + window.shape[0])[:, None], np.arange(left, left + window.shape[1])
    )
    distance = np.hypot(window_laterals - lateral, window_depths - depth)
    ring = (distance / ring_width).astype(int).ravel()
    sums = np.bincount(ring, weights=window.ravel())
    counts = np.bincount(ring)
    profile = sums[counts > 0] / counts[counts > 0]
    radii = (np.nonzero(counts)[0] + 0.5) * ring_width
    halfway = (profile[0] + 1.0) / 2
    above = np.nonzero(profile >= halfway)[0]
    if not above.size:
        return float("nan")
    first = above[0]
    if first == 0:
        return float(radii[0])
    # linear interpolation of the crossing between the last ring below and the first above
    inside, outside = profile[first - 1], profile[first]
    fraction = (halfway - inside) / (outside - inside)
    return float(radii[first - 1] + fraction * (radii[first] - radii[first - 1]))
