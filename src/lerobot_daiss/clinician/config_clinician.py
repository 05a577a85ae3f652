"""Settings of the scripted clinician: speeds, scan and confirmation parameters, variation.

SI units (m, m/s, rad/s, s). The speeds are nominal: each episode scales the probe's and
the needle's by its own speed factor (`ScriptedClinician.reset`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ClinicianConfig:
    """Nominal motion parameters (SI units), scaled per episode by the speed factors."""

    policy_rate_hz: float = 15.0
    travel_speed: float = 0.06
    """Probe and needle free-space speed (m/s)."""
    hover_height: float = 0.008
    """Height above the prior surface (m) from which the probe descends slowly."""
    descend_speed: float = 0.006
    press_depth: float = 0.0015
    """Indentation (m) past the first contact frame."""
    sweep_half_range: float = 0.015
    sweep_speed: float = 0.006
    sweep_slow_speed: float = 0.0025
    """Sweep speed (m/s) once the lesion has been seen: more views of its cross-sections."""
    sweep_past: float = 0.003
    """Sweep this far (m) past the last sighting before stopping."""
    cluster_distance: float = 0.003
    """Sightings closer than this (m, laterally and in depth in the image) are taken for
    the same structure."""
    min_sighting_extent: float = 0.001
    """Elevation range (m) over which a structure must show to be taken for the lesion."""
    min_sightings: int = 3
    """Sightings a structure needs to be taken for the lesion."""
    sighting_gap: float = 0.0015
    """Largest elevation gap (m) between sightings of one structure."""
    hold_timeout_s: float = 5.0
    """Time (s) holding the view without the tracker moving on after which the scan
    restarts, wider."""
    search_window: float = 0.012
    """Lesion sightings farther than this (m, laterally or in depth) from where the
    pre-operative prior puts it are taken for other structures and ignored."""
    lost_view_s: float = 2.0
    """Time (s) without the lesion in view while centring after which the scan restarts."""
    scan_speed: float = 0.005
    """Return-to-centre and centring speed of the probe (m/s)."""
    centre_tolerance: float = 0.0005
    """Lateral centroid offset (m) accepted as centred."""
    angular_speed: float = 0.6
    """Needle re-orientation speed (rad/s)."""
    stand_off: float = 0.05
    """Alignment waypoint distance (m) back along the direction from the entry point."""
    pre_entry_distance: float = 0.015
    approach_speed: float = 0.008
    approach_gap: float = 0.001
    """Needle tip stops this far (m) before the entry point, waiting for phase 3."""
    insert_speed: float = 0.006
    max_insert_lead: float = 0.0008
    """Farthest (m) the needle command may run ahead of the measured tip along the
    insertion direction (enough to push through the tissue's friction)."""
    stop_tolerance: float = 0.0002
    """Remaining distance (m) to the target at which the insertion counts as done."""
    speed_factor_range: tuple[float, float] = (0.8, 1.25)
    tremor_range: tuple[float, float] = (0.0001, 0.0002)
    """Per-episode tremor standard deviation range (m), per axis."""
    tremor_time_constant: float = 0.25
    """Tremor low-pass time constant (s)."""
    pause_probability: float = 0.3
    """Chance of a hesitation pause at each step boundary."""
    pause_range: tuple[float, float] = (0.2, 0.6)
    radius_bias: float = 0.00065
    """How far (m) the image-measured radius (the dark interior's half-way edge, which the
    point-spread function and the capsule's echoes narrow) falls short of the lesion's
    cross-section radius."""
    final_view_radius: float = 0.0019
    """Lesion cross-section radius (m) the final view (beside the inserted needle) should
    keep: a smaller disc is too few speckle cells to tell from the tissue reliably."""
    min_view_offset: float = 0.0005
    """Smallest final offset (m) of the imaging plane from the lesion centre; the needle
    line is then kept ``needle_clearance - min_view_offset`` off the plane at most."""
    needle_clearance: float = 0.0015
    """Needle distance from the imaging plane (m) at which it leaves the image (half the
    slice thickness plus the needle radius, with a margin)."""
    confirm_steps: tuple[float, ...] = (0.0, 0.00025, 0.0005)
    """Extra probe shifts (m) past the clearance, tried in turn on the side away from the
    needle, then the other, until the lesion shows beside the inserted needle."""
    confirm_frames: int = 2
    """Frames that must show the lesion where the plan puts it, within ``confirm_dwell``
    frames at one offset."""
    confirm_dwell: int = 8
    """Frames spent at one confirmation offset before the next is tried."""
    target_match_distance: float = 0.0025
    """Largest distance (m, in the image) between a detection and the planned target's
    image position for the detection to count as the lesion after the insertion (or the
    lesion's measured radius, if larger)."""
    final_hold_s: float = 1.0
    """Hold time (s) after the confirmation before `done` turns True."""
