"""What the sonographer reads from the ultrasound: where the lesion is and whether it shows.

* `lesion_cluster`: which target sightings of a sweep are the lesion (a structure seen
  over a range of elevations), not a lesion-like speckle patch;
* `largest_section`: the elevation of the lesion's largest cross-section, its lateral
  position and its measured radius, from those sightings;
* `needle_plane_offset`: how far off the imaging plane to keep the needle so that the
  final view beside the inserted needle still cuts the lesion well;
* `lesion_at_plan`: whether an image shows the lesion where the plan puts it.

Sweep elevations ``s`` are metres along the probe's elevation axis (tool-tip +y) from
the scan centre; image positions ``(lateral, depth)`` are metres in the image plane.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from lerobot_daiss.clinician.config_clinician import ClinicianConfig
from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.perception import UltrasoundFeatures, frame_point_to_image


class Sighting(NamedTuple):
    """A plausible target detection during a sweep (m)."""

    elevation: float
    """Probe elevation ``s`` from the scan centre when the image showed it."""
    radius: float
    lateral: float
    depth: float


class Section(NamedTuple):
    """The lesion's largest cross-section as the sweep saw it (m)."""

    elevation: float
    """Its sweep elevation ``s``."""
    lateral: float
    """The lesion's lateral position in the image there."""
    radius: float
    """Its measured radius (the image's, short of the true one by ``radius_bias``)."""


def lesion_cluster(sightings, config: ClinicianConfig) -> np.ndarray | None:
    """Mask of the sightings that are the lesion, or None if none look like it.

    ``sightings``: `Sighting` rows ``(s, radius, lateral, depth)``. A cluster is the
    sightings within ``cluster_distance`` of one sighting in the image and, in elevation,
    in one run without gaps over ``sighting_gap``. The lesion's is the cluster with the
    most sightings, and it must hold ``min_sightings`` spread over at least
    ``min_sighting_extent``: a lesion shows over a range of elevations, while a lesion-like
    speckle patch changes as soon as the plane moves on by a speckle cell.
    """
    if len(sightings) == 0:
        return None
    s, _, lateral, depth = np.asarray(sightings, dtype=float).T
    d = config.cluster_distance
    close = (np.abs(lateral[:, None] - lateral) <= d) & (np.abs(depth[:, None] - depth) <= d)
    order = np.argsort(s)
    best, best_count = None, 0
    for i in range(len(s)):
        members = order[close[i, order]]  # sorted by elevation
        runs = np.concatenate([[0], np.cumsum(np.diff(s[members]) > config.sighting_gap)])
        run = members[runs == runs[np.searchsorted(s[members], s[i])]]  # the run holding i
        if run.size > best_count:
            best, best_count = run, run.size
    if best_count < config.min_sightings or np.ptp(s[best]) < config.min_sighting_extent:
        return None
    mask = np.zeros(len(s), bool)
    mask[best] = True
    return mask


def largest_section(lesion_sightings) -> Section:
    """The largest cross-section of the lesion from its sightings (`lesion_cluster`'s).

    Fits ``radius² = a + b s + c s²`` (a disc cut of a sphere at elevation ``s``) to the
    strong sightings (at least half the largest radius) and takes the vertex, with its
    value as the measured radius. When the radii do not locate a peak within the
    sightings (fewer than five, no maximum, or a vertex outside them: a small lesion
    shows only near its centre, where its radius hardly changes), the section is the
    middle of the elevations over which the lesion showed (it shows symmetrically about
    its centre), with the largest sighting's radius. The lateral position is the mean of
    the sightings within half that radius of the section.
    """
    s, radius, lateral, _ = np.asarray(lesion_sightings, dtype=float).T
    best = int(np.argmax(radius))
    centre = 0.5 * float(s.min() + s.max())
    section_radius = float(radius[best])
    strong = radius >= 0.5 * radius[best]
    if strong.sum() >= 5:
        c2, c1, c0 = np.polyfit(s[strong], radius[strong] ** 2, 2)
        vertex = -c1 / (2 * c2) if c2 < 0 else np.nan
        if s[strong].min() <= vertex <= s[strong].max():
            centre = float(vertex)
            peak = c0 + c1 * centre + c2 * centre**2
            section_radius = float(
                np.clip(np.sqrt(max(peak, 0.0)), radius[strong].min(), radius[best])
            )
    near = np.abs(s - centre) <= 0.5 * radius[best]
    offset = float(np.mean(lateral[near])) if near.any() else float(lateral[best])
    return Section(centre, offset, section_radius)


def needle_plane_offset(measured_radius: float, config: ClinicianConfig) -> float:
    """Distance (m) to keep the needle line off the imaging plane, for a lesion whose
    largest cross-section measured ``measured_radius`` (m) in the image.

    After the insertion the probe shifts away from the needle until the needle leaves the
    slice (``needle_clearance`` between them), so the plane ends up ``needle_clearance -
    offset`` from the lesion centre. The offset is the smallest that leaves a cross-section
    of ``final_view_radius`` there, for the lesion radius ``measured_radius +
    radius_bias``, and it keeps the final plane at least ``min_view_offset`` off the
    centre (0 for a large lesion: the needle in plane).
    """
    c = config
    radius = measured_radius + c.radius_bias
    view_offset = np.sqrt(max(radius**2 - c.final_view_radius**2, 0.0))
    return c.needle_clearance - float(np.clip(view_offset, c.min_view_offset, c.needle_clearance))


def lesion_at_plan(
    ultrasound: UltrasoundFeatures, probe: Pose, target: np.ndarray, max_distance: float
) -> bool:
    """Whether the image shows the lesion where the plan puts it: a target detection within
    ``max_distance`` (m, in the image plane) of the image position of the planned
    ``target``, seen from the measured ``probe`` pose (both FR3 base); a dark patch
    elsewhere does not count."""
    if not (ultrasound.contact.in_contact and ultrasound.target.visible):
        return False
    lateral, _, depth = frame_point_to_image(
        target, quaternion.to_matrix(probe.quat), probe.position
    )
    centroid = ultrasound.target.centroid
    return bool(np.hypot(centroid[0] - lateral, centroid[1] - depth) <= max_distance)
