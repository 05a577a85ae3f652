"""Features of a B-mode ultrasound image, from the image and the probe pose only.

Runs on real (capture-card) images as well as simulated ones: nothing here knows the
simulator's ground truth. It feeds the phase tracker (tissue contact, target in plane)
and the planner (the target's position, refined from the image).

**Probe tool-tip frame**: origin at the centre of the transducer face; +z along the beam
(into tissue), +x along the array (lateral), +y elevation (normal of the imaging plane).
**Image**: rows are depth from 0 (the face) to ``max_depth``; columns are lateral from
``-lateral_width / 2`` (column 0) to ``+lateral_width / 2``. A point of the image is
``(lateral, depth)`` in metres, i.e. the tool-tip-frame point ``(lateral, 0, depth)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

ROTATION_TOLERANCE = 1e-5
"""Largest accepted deviation of ``R^T R`` from the identity (and of det R from 1)."""


def check_probe_pose(probe_R: np.ndarray, probe_p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate a tool-tip pose; returns ``(R, p)`` as float64 arrays (3, 3) and (3,).

    Raises ValueError naming the offending value: wrong shape, NaN/inf, or a matrix that
    is not a proper rotation.
    """
    R = np.asarray(probe_R, dtype=float)
    p = np.asarray(probe_p, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"probe_R must have shape (3, 3), got {R.shape}")
    if p.shape != (3,):
        raise ValueError(f"probe_p must have shape (3,), got {p.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError(f"probe_R must be finite, got {R.tolist()}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"probe_p must be finite, got {p.tolist()}")
    orthonormality_error = np.abs(R.T @ R - np.eye(3)).max()
    if orthonormality_error > ROTATION_TOLERANCE or abs(np.linalg.det(R) - 1) > ROTATION_TOLERANCE:
        raise ValueError(
            f"probe_R must be a rotation matrix (orthonormal, det +1); "
            f"max |R^T R - I| = {orthonormality_error:.3g}, det = {np.linalg.det(R):.6g}"
        )
    return R, p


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


@dataclass(frozen=True)
class TargetDetection:
    """The hypoechoic target (lesion) in the image, or its absence.

    Attributes:
        visible: a lesion-like dark blob was found (``confidence >= 0.5``).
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


@dataclass(frozen=True)
class UltrasoundFeatures:
    """All features of one frame (target and needle are absent without contact)."""

    contact: ContactEstimate
    target: TargetDetection
    needle: NeedleDetection


_NAN_PAIR = (float("nan"), float("nan"))
_OPENING_RADIUS = 0.5e-3
"""Opening of the dark mask (m): cuts thin bridges between a lesion and dark speckle."""
_SURROUND_WIDTH = 1.0e-3
"""Width (m) of the ring around a blob whose grey level the blob must contrast with."""
_SHADOW_MARGIN = 1.0e-3
"""Margin (m) around a needle's line and shadow within which target blobs are not trusted."""
_MAX_SHADOWED_SHARE = 0.25
"""Largest share of a target blob's pixels that may lie on the needle or in its shadow."""
_LEVEL_SMOOTHING = 0.5e-3
"""Gaussian smoothing (m) of the image from which the tissue level and the no-signal
mask are taken."""
_TISSUE_FLOOR = 20.0
"""Grey level below which a smoothed pixel counts as no signal (shadow, fluid, outside)."""
TARGET_NOT_VISIBLE = TargetDetection(False, 0.0, _NAN_PAIR, _NAN_PAIR, float("nan"))
NEEDLE_NOT_VISIBLE = NeedleDetection(False, float("nan"), _NAN_PAIR, _NAN_PAIR, 0.0)


def detect_contact(
    image: np.ndarray,
    geometry: ImagingGeometry,
    *,
    dark_level: float = 25.0,
    texture_level: float = 4.0,
    min_coverage: float = 0.5,
) -> ContactEstimate:
    """Tissue contact from the near field (5–50 % of the depth) of a B-mode image.

    A column shows tissue if its mean grey level exceeds ``dark_level`` and it has speckle
    texture (mean absolute lateral grey difference above ``texture_level``; this rejects
    the uniform horizontal ring-down bands of an uncoupled probe).
    """
    image = geometry.check_image(image)
    near_field = image[geometry.height_px // 20 : geometry.height_px // 2].astype(np.float32)
    column_mean = near_field.mean(axis=0)
    lateral_difference = np.abs(np.diff(near_field, axis=1)).mean(axis=0)
    texture = np.concatenate([lateral_difference[:1], lateral_difference])
    coverage = float(np.mean((column_mean > dark_level) & (texture > texture_level)))
    return ContactEstimate(coverage >= min_coverage, coverage, float(near_field.mean()))


def detect_target(
    image: np.ndarray,
    geometry: ImagingGeometry,
    *,
    min_radius: float = 0.7e-3,
    max_radius: float = 7.0e-3,
    dark_fraction: float = 0.75,
    anechoic_fraction: float = 0.15,
    null_level: float = 0.25,
    max_null_share: float = 0.5,
    smoothing: float = 0.35e-3,
    speckle_cell: float = 0.6e-6,
    contrast_floor: float = 0.25,
    contrast_per_cell: float = 0.6,
    needle: NeedleDetection | None = None,
) -> TargetDetection:
    """Find the hypoechoic target: a round blob, darker than the tissue but not anechoic.

    The image is divided by the tissue's median grey level at each depth (TGC and
    attenuation vary with depth). For the segmentation this relative image is limited to
    [``null_level``, 1] and smoothed (Gaussian, ``smoothing`` metres): a bright capsule or
    specular echo next to a small lesion then cannot bleed into it, nor a few speckle nulls
    (near-black pixels of fully developed speckle) make tissue look dark. Pixels below
    ``dark_fraction``, after a morphological opening, form candidate blobs (connected
    components) with an equivalent radius in [``min_radius``, ``max_radius``].
    Dropped are blobs touching the image border (cut off: their centroid would be biased),
    blobs whose core is mostly (3/4) below ``anechoic_fraction`` in the raw image
    (speckle-free fluid, a vessel, or shadow), and blobs with more than ``max_null_share``
    of their pixels below ``null_level`` (a cluster of speckle nulls: a lesion's weak
    scatterers keep most of its pixels grey).
    A blob's confidence is its darkness times its roundness (axis ratio in metres). The
    darkness needs the blob's mean below ``dark_fraction`` and its contrast (the raw mean of
    the 1 mm ring around it minus the blob's limited mean) above a scale-adaptive floor,
    ``contrast_floor + contrast_per_cell / sqrt(n)``, with ``n`` the number of speckle
    cells (``speckle_cell`` m² each) the blob covers: a small blob averages few
    independent speckle cells, so it must stand out more to count as a lesion.
    With a visible ``needle`` (`detect_needle` on the same image), blobs lying mostly (over
    a quarter of their pixels) on the needle's line or in its acoustic shadow (the beam
    lines below it) are dropped too: there a dark patch is the shadow, not tissue.
    The most confident blob wins, visible if its confidence is ≥ 0.5. Its radius is where
    the radial grey profile around the centroid climbs halfway back to the tissue level:
    the dark interior, so a bright rim is not included.
    """
    image = geometry.check_image(image)
    smooth = cv2.GaussianBlur(
        image.astype(np.float32),
        (0, 0),
        sigmaX=_LEVEL_SMOOTHING / geometry.col_spacing,
        sigmaY=_LEVEL_SMOOTHING / geometry.row_spacing,
    )
    tissue = smooth > _TISSUE_FLOOR
    if np.count_nonzero(tissue) < smooth.size // 10:
        return TARGET_NOT_VISIBLE
    tissue_level = _tissue_level_by_depth(smooth, tissue, geometry)
    raw_relative = (image / tissue_level).astype(np.float32)
    limited = np.clip(raw_relative, null_level, 1.0)
    relative_image = cv2.GaussianBlur(
        limited,
        (0, 0),
        sigmaX=smoothing / geometry.col_spacing,
        sigmaY=smoothing / geometry.row_spacing,
    )
    opening = _ellipse_kernel(geometry, _OPENING_RADIUS)
    dark = cv2.morphologyEx(
        (relative_image < dark_fraction).astype(np.uint8), cv2.MORPH_OPEN, opening
    )
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(dark, connectivity=8)
    shadowed = None if needle is None else needle_shadow_mask(needle, geometry)

    pixel_area = geometry.row_spacing * geometry.col_spacing
    min_area, max_area = np.pi * min_radius**2 / pixel_area, np.pi * max_radius**2 / pixel_area
    height, width = geometry.shape
    ring_kernel = _ellipse_kernel(geometry, _SURROUND_WIDTH)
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
        if _is_anechoic(raw, mask, opening, anechoic_fraction):
            continue
        if np.mean(raw[mask] < null_level) > max_null_share:
            continue
        if shadowed is not None and np.mean(shadowed[box][mask]) > _MAX_SHADOWED_SHARE:
            continue
        relative = float(relative_image[box][mask].mean())
        surround = cv2.dilate(mask.astype(np.uint8), ring_kernel) > 0
        surround &= ~mask
        contrast = float(raw[surround].mean()) - float(limited[box][mask].mean())
        required = contrast_floor + contrast_per_cell / np.sqrt(area * pixel_area / speckle_cell)
        darkness = np.clip((dark_fraction - 0.05 - relative) / 0.1, 0.0, 1.0)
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
    col, row = (float(c) for c in centroids[best])
    lateral, depth = geometry.pixel_to_image(row, col)
    radius = _edge_radius(raw_relative, geometry, (row, col), max_radius)
    return TargetDetection(
        visible=best_confidence >= 0.5,
        confidence=best_confidence,
        centroid_px=(row, col),
        centroid=(float(lateral), float(depth)),
        radius=radius,
    )


def needle_shadow_mask(
    needle: NeedleDetection, geometry: ImagingGeometry, margin: float = _SHADOW_MARGIN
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


def _is_anechoic(
    raw_relative: np.ndarray, mask: np.ndarray, erosion: np.ndarray, echo_free_level: float
) -> bool:
    """Whether most (3/4) of a blob's core (the mask eroded, or the mask if that leaves
    too little) lies below ``echo_free_level``: fluid or shadow rather than a lesion, whose
    speckle keeps most of its pixels above it."""
    core = cv2.erode(mask.astype(np.uint8), erosion).astype(bool)
    if np.count_nonzero(core) < 4:
        core = mask
    return float(np.mean(raw_relative[core] < echo_free_level)) > 0.75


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
    smooth: np.ndarray, tissue: np.ndarray, geometry: ImagingGeometry
) -> np.ndarray:
    """Typical tissue grey level at each depth (H, 1): the median of each row's tissue
    pixels, smoothed over 2 mm of depth (TGC and attenuation make brightness vary with
    depth; a lesion covers too little of a row to move its median)."""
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
    return np.maximum(level, _TISSUE_FLOOR)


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


def detect_needle(
    image: np.ndarray,
    geometry: ImagingGeometry,
    *,
    bright_level: float = 190.0,
    min_length: float = 5.0e-3,
    min_elongation: float = 3.0,
    line_halfwidth: float = 0.6e-3,
) -> NeedleDetection:
    """Find the needle: the longest straight, thin, bright line in the image.

    Pixels at or above ``bright_level`` are grouped into connected components, each fitted
    with a line by principal components in metres (pixels are not square); the longest
    component at least ``min_length`` long and ``min_elongation`` times longer than wide
    seeds the needle. All bright pixels along that line are then gathered (joining pieces
    the speckle broke apart), and of the parallel lines there (the needle and its
    reverberation echoes below it) the one nearest the probe, within ``line_halfwidth``,
    is the needle. Its deeper end is the tip (needles are inserted from the surface).
    A needle crossing the plane out of it shows only as a dot and is not reported.
    """
    image = geometry.check_image(image)
    bright = (image >= bright_level).astype(np.uint8)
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
        if length >= min_length and elongation >= min_elongation and length > seed_length:
            seed, seed_length = (centre, direction), length
    if seed is None:
        return NEEDLE_NOT_VISIBLE

    centre, direction = seed
    normal = np.array([-direction[1], direction[0]])
    offsets = points - centre
    near_line = np.abs(offsets @ normal) <= 4 * line_halfwidth
    on_line = points[_contiguous_run(offsets @ direction, near_line)]
    centre, direction, along, across = _fit_line(on_line)
    if direction[1] < 0 or (direction[1] == 0 and direction[0] < 0):
        direction, along = -direction, -along
    towards_probe = -across if direction[0] >= 0 else across
    needle_line = towards_probe >= np.percentile(towards_probe, 90) - line_halfwidth
    tip_lateral, tip_depth = centre + along[needle_line].max() * direction
    tip_row, tip_col = geometry.image_to_pixel(tip_lateral, tip_depth)
    return NeedleDetection(
        visible=True,
        angle=float(np.arctan2(direction[1], direction[0])),
        tip_px=(float(tip_row), float(tip_col)),
        tip=(float(tip_lateral), float(tip_depth)),
        length=float(np.ptp(along[needle_line])),
    )


def _contiguous_run(along: np.ndarray, near: np.ndarray, max_gap: float = 2.0e-3) -> np.ndarray:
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


def extract_features(image: np.ndarray, geometry: ImagingGeometry) -> UltrasoundFeatures:
    """Contact, target and needle of one frame, with default detector settings; the target
    detector is given the needle, so its line and shadow are not taken for the lesion."""
    contact = detect_contact(image, geometry)
    if not contact.in_contact:
        return UltrasoundFeatures(contact, TARGET_NOT_VISIBLE, NEEDLE_NOT_VISIBLE)
    needle = detect_needle(image, geometry)
    return UltrasoundFeatures(contact, detect_target(image, geometry, needle=needle), needle)
