"""Simulated B-mode ultrasound of the gel phantom: the image of the plane under the probe.

A slice-and-convolve model (docs/architecture.md, "Simulated ultrasound"): sample the
phantom's labels on the imaging plane, add specular echoes at impedance boundaries and the
needle (with its reverberation tail), attenuate with depth and shadow behind reflectors
through the cumulative transmission, multiply in speckle (complex scatterers drawn from a
seeded hash of the 3-D position, so the speckle moves with the tissue), convolve with a
Gaussian point-spread function, add a little electronic noise, apply time-gain compensation
and log-compress to 8 bits. The model works in baseband (I/Q): the envelope of the blurred
complex scatterer field is Rayleigh-distributed, as fully developed speckle is.

Poses are tool-tip poses of the probe in the phantom frame (see
:mod:`lerobot_daiss.sim.phantom` and :mod:`lerobot_daiss.perception`).
"""

from __future__ import annotations

import numbers
import zlib
from dataclasses import dataclass

import cv2
import numpy as np

from lerobot_daiss.perception import ImagingGeometry, check_probe_pose
from lerobot_daiss.sim.phantom import AcousticProperties, Label, PhantomSpec

_HASH_OFFSET = float(1 << 13)
"""Added to (float32) cell indices so that truncation floors them; covers ±8192 cells."""
_HASH_AXES = (
    np.uint64(0x9E3779B97F4A7C15),
    np.uint64(0xC2B2AE3D27D4EB4F),
    np.uint64(0x165667B19E3779F9),
)
_MIX = (np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB))
_FACE_IMPEDANCE = 1.55
"""Acoustic impedance (MRayl) of the transducer's matching layer: an air gap reflects all."""
_MAX_REFLECTION = np.float32(1 - 1e-6)
"""Cap on the intensity reflection coefficient (keeps the log-transmission finite)."""
_COUPLANT = AcousticProperties(0.0, _FACE_IMPEDANCE, 0.0, 0.0)
"""Coupling gel between the probe face and the phantom surface: anechoic, matched."""


@dataclass(frozen=True)
class ScannerSettings:
    """Transducer, beam and display settings of the simulated scanner (SI units).

    Echo amplitudes (``boundary_echo``, ``needle_echo``, ``electronic_noise``) are relative
    to the RMS speckle amplitude of a unit-amplitude, fully occupied scatterer field.
    """

    centre_frequency: float = 7.5e6
    """Hz; scales the tissue attenuation (dB / (cm · MHz))."""
    psf_sigma_axial: float = 0.28e-3
    psf_sigma_lateral: float = 0.45e-3
    slice_thickness: float = 1.5e-3
    """Elevation beam width (FWHM) around the imaging plane."""
    speckle_cell: float | None = None
    """Edge of the cubic cells of the 3-D scatterer field; None: the finer pixel spacing."""
    tgc_compensation: float = 0.9
    """Fraction of the background gel's attenuation undone by time-gain compensation."""
    dynamic_range_db: float = 60.0
    gel_grey_level: float = 120.0
    """Display grey level of the background gel's mean echo power."""
    boundary_echo: float = 60.0
    """Specular echo of an impedance boundary per unit amplitude reflection coefficient."""
    needle_radius: float = 0.6e-3
    needle_echo: float = 25.0
    needle_shadow: float = 0.7
    """Fraction of the amplitude the needle blocks below itself."""
    reverberation_spacing: float = 1.5e-3
    reverberation_count: int = 4
    reverberation_decay: float = 0.3
    electronic_noise: float = 1e-3
    """RMS receiver noise before TGC; 0 disables it."""
    noise_frames: int = 8
    """Number of precomputed noise fields the frames cycle through."""
    couplant_thickness: float = 2e-3
    """Gel film above the phantom surface that still couples the probe when in contact."""

    def __post_init__(self) -> None:
        positive = (
            "centre_frequency",
            "psf_sigma_axial",
            "psf_sigma_lateral",
            "slice_thickness",
            "dynamic_range_db",
            "needle_radius",
            "reverberation_spacing",
        )
        for name in positive:
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, got {value}")
        for name in ("tgc_compensation", "needle_shadow", "reverberation_decay"):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {value}")
        for name in ("boundary_echo", "needle_echo", "electronic_noise", "couplant_thickness"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be >= 0, got {value}")
        if self.speckle_cell is not None and not (
            np.isfinite(self.speckle_cell) and self.speckle_cell > 0
        ):
            raise ValueError(f"speckle_cell must be positive or None, got {self.speckle_cell}")
        if self.reverberation_count < 0 or self.noise_frames < 1:
            raise ValueError(
                f"reverberation_count={self.reverberation_count} must be >= 0 and "
                f"noise_frames={self.noise_frames} >= 1"
            )


class UltrasoundSimulator:
    """Renders the B-mode image (uint8, height × width) of a linear probe on a phantom.

    Everything that does not depend on the pose (pixel grid, material tables, PSF,
    TGC curve, noise fields) is computed here once. ``seed`` fixes the speckle field and
    the electronic noise: the same seed and the same inputs give the same image.
    """

    def __init__(
        self,
        phantom: PhantomSpec,
        height: int = 128,
        width: int = 128,
        seed: int = 0,
        *,
        lateral_width: float = 0.040,
        max_depth: float = 0.060,
        settings: ScannerSettings | None = None,
    ) -> None:
        self.phantom = phantom
        self.geometry = ImagingGeometry(height, width, lateral_width, max_depth)
        self.settings = settings = ScannerSettings() if settings is None else settings
        self.seed = int(seed)
        geometry = self.geometry

        cell = settings.speckle_cell or min(geometry.row_spacing, geometry.col_spacing)
        self._inverse_speckle_cell = 1.0 / cell
        self._laterals = geometry.laterals().astype(np.float32)[None, :]
        self._depths = geometry.depths().astype(np.float32)[:, None]

        self._couplant_label = len(phantom.materials)  # one label past the phantom's
        table = {
            name: np.append(phantom.material_table(name), getattr(_COUPLANT, name))
            for name in AcousticProperties.__dataclass_fields__
        }
        nepers_per_db = np.log(10.0) / 20.0
        round_trip_db_per_row = 2 * settings.centre_frequency * 1e-6 * geometry.row_spacing * 100
        self._impedance = table["impedance"].astype(np.float32)
        self._attenuation_step = (
            table["attenuation"] * round_trip_db_per_row * nepers_per_db
        ).astype(np.float32)
        self._density_threshold = (
            np.round(table["scatter_density"] * 65536).clip(0, 65535).astype(np.uint16)
        )

        axial_kernel = _gaussian_kernel(settings.psf_sigma_axial / geometry.row_spacing)
        lateral_kernel = _gaussian_kernel(settings.psf_sigma_lateral / geometry.col_spacing)
        self._psf_size = (lateral_kernel.size, axial_kernel.size)
        self._psf_sigma = (
            settings.psf_sigma_lateral / geometry.col_spacing,
            settings.psf_sigma_axial / geometry.row_spacing,
        )
        speckle_gain = np.sqrt(1.5 / (np.sum(axial_kernel**2) * np.sum(lateral_kernel**2)))
        self._scatter_amplitude = (table["scatter_amplitude"] * speckle_gain / 32767.5).astype(
            np.float32
        )
        line_gain = 1.0 / axial_kernel[axial_kernel.size // 2]
        self._lateral_gradient_weight = np.float32(
            (geometry.row_spacing / geometry.col_spacing) ** 2
        )
        self._boundary_gain = np.float32(settings.boundary_echo * line_gain)
        self._needle_gain = np.float32(settings.needle_echo * line_gain)

        gel = phantom.materials[Label.GEL]
        gel_power = gel.scatter_density * gel.scatter_amplitude**2
        self._log_scale = 255.0 / settings.dynamic_range_db * 10.0 / np.log(10.0)
        self._log_offset = settings.gel_grey_level - self._log_scale * np.log(gel_power)
        self._power_floor = np.float32(gel_power * 10 ** (-(settings.dynamic_range_db + 10) / 10))

        rows = np.arange(geometry.height_px, dtype=np.float32)[:, None]
        self._tgc_log = settings.tgc_compensation * self._attenuation_step[Label.GEL] * rows

        rng = np.random.default_rng(self.seed)
        self._seed_key = np.uint64(rng.integers(0, 2**63, dtype=np.uint64))
        noise_sigma = settings.electronic_noise / np.sqrt(2.0)  # per I/Q component
        shape = (settings.noise_frames, 2, geometry.height_px, geometry.width_px)
        self._noise = (
            rng.standard_normal(shape, dtype=np.float32) * noise_sigma * np.exp(self._tgc_log)
        ).astype(np.float32)

        self._needle_step = 0.5 * min(geometry.row_spacing, geometry.col_spacing)
        self._needle_half_slab = settings.slice_thickness / 2 + settings.needle_radius
        needle_width_px = max(1, round(2 * settings.needle_radius / geometry.col_spacing))
        self._needle_width_kernel = np.ones((1, needle_width_px), np.uint8)
        spacing_rows = settings.reverberation_spacing / geometry.row_spacing
        self._reverberations = [
            (round(k * spacing_rows), np.float32(settings.reverberation_decay**k))
            for k in range(1, settings.reverberation_count + 1)
            if 0 < round(k * spacing_rows) < geometry.height_px
        ]

    def render(
        self,
        probe_R: np.ndarray,
        probe_p: np.ndarray,
        in_contact: bool | float,
        needle: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """B-mode image (uint8, (height, width)) for a probe tool-tip pose in the phantom frame.

        Args:
            probe_R: (3, 3) rotation of the probe tool-tip frame in the phantom frame.
            probe_p: (3,) position of the transducer-face centre, metres.
            in_contact: acoustic coupling, False/0 (no image, all black) … True/1; a float
                in between scales the echo amplitude.
            needle: ``(tip, tail)`` (3,) points of the needle axis in the phantom frame,
                metres, or None. Only its part inside the gel shows.
        """
        R, p = check_probe_pose(probe_R, probe_p)
        coupling = _coupling_fraction(in_contact)
        segment = _check_needle(needle)
        if coupling == 0.0:
            return np.zeros(self.geometry.shape, np.uint8)

        x, y, z = self._sample_points(R, p)
        labels = self._labels(x, y, z)
        impedance = self._impedance[labels]
        reflection = _reflection_coefficients(impedance)
        gain = self._round_trip_gain(labels, reflection) * np.float32(coupling)
        occupancy = None if segment is None else self._needle_occupancy(R, p, *segment)
        if occupancy is not None:
            needle_echo = self._reverberated(occupancy * self._needle_gain * gain)
            gain *= self._needle_transmission(occupancy)

        cells = self._speckle_cells(x, y, z)
        occupied = cells[..., 2] < self._density_threshold[labels]
        amplitude = np.where(occupied, self._scatter_amplitude[labels], np.float32(0)) * gain
        real = amplitude * (cells[..., 0].astype(np.float32) - np.float32(32767.5))
        imag = amplitude * (cells[..., 1].astype(np.float32) - np.float32(32767.5))
        specular = np.sqrt(reflection) * self._incidence_factor(impedance)
        specular[0] = 0.0  # the face's own ring-down is not part of the image
        real += specular * self._boundary_gain * gain
        if occupancy is not None:
            real += needle_echo

        sigma_lateral, sigma_axial = self._psf_sigma
        real = cv2.GaussianBlur(real, self._psf_size, sigmaX=sigma_lateral, sigmaY=sigma_axial)
        imag = cv2.GaussianBlur(imag, self._psf_size, sigmaX=sigma_lateral, sigmaY=sigma_axial)
        if self.settings.electronic_noise > 0:
            noise = self._noise[self._noise_index(R, p, coupling, segment)]
            real += noise[0]
            imag += noise[1]
        power = real * real + imag * imag + self._power_floor
        grey = cv2.log(power) * self._log_scale + self._log_offset
        return np.clip(grey, 0, 255).astype(np.uint8)

    def _sample_points(
        self, R: np.ndarray, p: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Phantom-frame x, y, z (float32, (H, W) each) of every pixel centre of the plane."""
        R32, p32 = R.astype(np.float32), p.astype(np.float32)
        return tuple(
            p32[axis] + self._laterals * R32[axis, 0] + self._depths * R32[axis, 2]
            for axis in range(3)
        )

    def _labels(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Phantom labels of the sample points, with the coupling-gel film above the block's
        top surface (``couplant_thickness``) given the extra couplant label."""
        labels = self.phantom.labels_xyz(x, y, z)
        if z.max() >= 0.0:
            half_x, half_y = self.phantom.size[0] / 2, self.phantom.size[1] / 2
            couplant = (
                (labels == Label.AIR)
                & (z >= 0.0)
                & (z < self.settings.couplant_thickness)
                & (np.abs(x) <= half_x)
                & (np.abs(y) <= half_y)
            )
            labels[couplant] = self._couplant_label
        return labels

    def _round_trip_gain(self, labels: np.ndarray, reflection: np.ndarray) -> np.ndarray:
        """Amplitude factor (H, W) of an echo from each pixel: transmission through every
        boundary above it and the tissue's attenuation, both ways, then time-gain
        compensation."""
        log_step = (
            np.log1p(-np.minimum(reflection, _MAX_REFLECTION)) - self._attenuation_step[labels]
        )
        return np.exp(np.cumsum(log_step, axis=0) - log_step + self._tgc_log)

    def _incidence_factor(self, impedance: np.ndarray) -> np.ndarray:
        """cos² of the angle between the beam and each boundary's normal (from the impedance
        gradient, in metres): specular echoes fade as boundaries turn parallel to the beam."""
        axial = cv2.Sobel(impedance, cv2.CV_32F, 0, 1, ksize=3)
        lateral = cv2.Sobel(impedance, cv2.CV_32F, 1, 0, ksize=3)
        axial *= axial
        lateral *= lateral
        return axial / (axial + self._lateral_gradient_weight * lateral + np.float32(1e-12))

    def _speckle_cells(self, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Four uniform uint16 draws per sample point, a hash of its speckle cell and seed."""
        h = self._seed_key
        for coordinate, axis_key in zip((x, y, z), _HASH_AXES, strict=True):
            cell = (coordinate * self._inverse_speckle_cell + _HASH_OFFSET).astype(np.uint64)
            h = h ^ (cell * axis_key)
        h ^= h >> np.uint64(30)
        h *= _MIX[0]
        h ^= h >> np.uint64(27)
        h *= _MIX[1]
        h ^= h >> np.uint64(31)
        return h.view(np.uint16).reshape(*x.shape, 4)

    def _needle_occupancy(
        self, R: np.ndarray, p: np.ndarray, tip: np.ndarray, tail: np.ndarray
    ) -> np.ndarray | None:
        """Needle echo weight per pixel (float32, (H, W)) or None if it misses the slice.

        The needle axis is clipped to the gel block, the image and the elevation slab; the
        remaining part is sampled finely, splatted with a Gaussian elevation profile and
        widened laterally to the needle's diameter.
        """
        geometry = self.geometry
        length, width, height = self.phantom.size
        half_x, half_y = length / 2, width / 2
        local_tail, local_tip = (tail - p) @ R, (tip - p) @ R
        start = np.concatenate([local_tail, tail])
        end = np.concatenate([local_tip, tip])
        half_width, half_slab = geometry.lateral_width / 2, self._needle_half_slab
        lower = np.array([-half_width, -half_slab, 0.0, -half_x, -half_y, -height])
        upper = np.array([half_width, half_slab, geometry.max_depth, half_x, half_y, 0.0])
        interval = _clip_segment(start, end, lower, upper)
        if interval is None:
            return None
        t0, t1 = interval
        n = int(np.ceil(np.linalg.norm(tip - tail) * (t1 - t0) / self._needle_step)) + 1
        t = np.linspace(t0, t1, n)[:, None]
        points = local_tail + t * (local_tip - local_tail)
        weight = np.exp(-2.0 * (points[:, 1] / half_slab) ** 2).astype(np.float32)
        rows = np.clip((points[:, 2] / geometry.row_spacing).astype(int), 0, geometry.height_px - 1)
        cols = np.clip(
            ((points[:, 0] + half_width) / geometry.col_spacing).astype(int),
            0,
            geometry.width_px - 1,
        )
        occupancy = np.zeros(geometry.shape, np.float32)
        np.maximum.at(occupancy, (rows, cols), weight)
        return cv2.dilate(occupancy, self._needle_width_kernel)

    def _needle_transmission(self, occupancy: np.ndarray) -> np.ndarray:
        """Amplitude passing the needle, per pixel: each beam line (column) is blocked once,
        below its strongest needle echo."""
        blocking = np.maximum.accumulate(occupancy, axis=0)
        transmission = np.ones_like(occupancy)
        transmission[1:] -= self.settings.needle_shadow * blocking[:-1]
        return transmission

    def _reverberated(self, echo: np.ndarray) -> np.ndarray:
        """The needle echo plus its reverberation tail: fading copies deeper along the beam."""
        total = echo.copy()
        for shift, amplitude in self._reverberations:
            total[shift:] += amplitude * echo[:-shift]
        return total

    def _noise_index(
        self,
        R: np.ndarray,
        p: np.ndarray,
        coupling: float,
        segment: tuple[np.ndarray, np.ndarray] | None,
    ) -> int:
        """Which noise field a frame gets: a checksum of its inputs (so inputs fix the image)."""
        parts = [R.tobytes(), p.tobytes(), np.float64(coupling).tobytes()]
        if segment is not None:
            parts += [segment[0].tobytes(), segment[1].tobytes()]
        return zlib.crc32(b"".join(parts)) % self.settings.noise_frames


def _reflection_coefficients(impedance: np.ndarray) -> np.ndarray:
    """Intensity reflection coefficient at the top of each pixel (H, W): against the pixel
    above it, and for the first row against the transducer face."""
    reflection = np.empty_like(impedance)
    first = impedance[0]
    reflection[0] = ((first - _FACE_IMPEDANCE) / (first + _FACE_IMPEDANCE)) ** 2
    reflection[1:] = ((impedance[1:] - impedance[:-1]) / (impedance[1:] + impedance[:-1])) ** 2
    return reflection


def _gaussian_kernel(sigma_px: float) -> np.ndarray:
    """The 1-D Gaussian kernel cv2.GaussianBlur uses for ``sigma_px`` (size ≥ ±3 sigma)."""
    size = 2 * int(np.ceil(3 * sigma_px)) + 1
    return cv2.getGaussianKernel(size, sigma_px).ravel()


def _coupling_fraction(in_contact: bool | float) -> float:
    """``in_contact`` as a coupling fraction in [0, 1] (ValueError otherwise)."""
    if isinstance(in_contact, bool | np.bool_):
        return float(in_contact)
    if isinstance(in_contact, numbers.Real) and 0.0 <= in_contact <= 1.0:  # rejects NaN too
        return float(in_contact)
    raise ValueError(f"in_contact must be a bool or a float in [0, 1], got {in_contact!r}")


def _check_needle(
    needle: tuple[np.ndarray, np.ndarray] | None,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Validate ``(tip, tail)``: two distinct finite 3-vectors (ValueError otherwise)."""
    if needle is None:
        return None
    if len(needle) != 2:
        raise ValueError(f"needle must be (tip, tail) or None, got {len(needle)} items")
    tip, tail = (np.asarray(point, dtype=float) for point in needle)
    for name, point in (("needle tip", tip), ("needle tail", tail)):
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ValueError(f"{name} must be a finite 3-vector, got {point.tolist()}")
    if np.linalg.norm(tip - tail) < 1e-9:
        raise ValueError(f"needle tip and tail coincide: {tip.tolist()}")
    return tip, tail


def _clip_segment(
    start: np.ndarray, end: np.ndarray, lower: np.ndarray, upper: np.ndarray
) -> tuple[float, float] | None:
    """Parameter interval [t0, t1] ⊂ [0, 1] where ``start + t (end - start)`` is in the box.

    Liang–Barsky clipping against ``lower ≤ · ≤ upper`` per coordinate; None if empty.
    """
    delta = end - start
    moving = np.abs(delta) > 1e-12
    if np.any(~moving & ((start < lower) | (start > upper))):
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lower = (lower - start) / delta
        t_upper = (upper - start) / delta
    t0 = max(0.0, np.minimum(t_lower, t_upper)[moving].max(initial=0.0))
    t1 = min(1.0, np.maximum(t_lower, t_upper)[moving].min(initial=1.0))
    return (t0, t1) if t1 > t0 else None
