"""Phase tracker on recorded observation sequences (features + poses per frame)."""

import numpy as np
import pytest

from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.perception import (
    NEEDLE_NOT_VISIBLE,
    TARGET_NOT_VISIBLE,
    ContactEstimate,
    TargetDetection,
    UltrasoundFeatures,
)
from lerobot_daiss.phases import Phase, PhaseTracker, PhaseTrackerConfig

DT = 1 / 15
DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # tool +z down; probe +y (plane normal) = -y world
PROBE = Pose(np.array([0.5, 0.0, 0.1]), DOWN)
ENTRY = np.array([0.53, 0.0, 0.1])


def features(contact=True, target_at=None, coverage=0.9):
    target = (
        TargetDetection(True, 0.9, (60.0, 64.0), target_at, 0.003)
        if target_at is not None
        else TARGET_NOT_VISIBLE
    )
    return UltrasoundFeatures(ContactEstimate(contact, coverage, 80.0), target, NEEDLE_NOT_VISIBLE)


def needle_pose(tip, tilt_out_of_plane=0.0):
    # Needle axis in the x–z plane (the probe's image plane), 45° down towards -x,
    # optionally tilted out of the plane about the x axis.
    axis = np.array([-np.cos(np.pi / 4), 0.0, -np.sin(np.pi / 4)])
    c, s = np.cos(tilt_out_of_plane), np.sin(tilt_out_of_plane)
    axis = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ axis
    z = axis
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    rot = np.column_stack((x, np.cross(z, x), z))
    return Pose(np.asarray(tip, float), quaternion.from_matrix(rot))


def run(tracker, frames):
    return [tracker.update(f, probe, needle, ENTRY, DT) for f, probe, needle in frames]


def far_needle():
    return needle_pose([0.6, 0.1, 0.2])


def test_full_procedure_passes_through_all_phases_in_order():
    tracker = PhaseTracker()
    frames = [(features(contact=False), PROBE, far_needle())] * 5
    frames += [(features(), PROBE, far_needle())] * 4  # contact
    frames += [(features(target_at=(0.01, 0.03)), PROBE, far_needle())] * 4  # off-centre
    frames += [(features(target_at=(0.001, 0.03)), PROBE, far_needle())] * 7  # centred
    frames += [(features(target_at=(0.001, 0.03)), PROBE, needle_pose(ENTRY))] * 4
    phases = run(tracker, frames)
    assert phases[4] == Phase.PROBE_POSITIONING
    assert phases[7] == Phase.ANATOMICAL_SCANNING  # 3rd frame of contact
    assert phases[12] == Phase.ANATOMICAL_SCANNING  # off-centre target does not count
    assert Phase.NEEDLE_ALIGNMENT in phases[13:20]
    assert phases[-1] == Phase.NEEDLE_INSERTION
    assert np.all(np.diff(phases) >= 0)


def test_flickering_contact_at_the_threshold_does_not_chatter_or_advance():
    tracker = PhaseTracker(PhaseTrackerConfig(contact_frames=3))
    flicker = [(features(contact=bool(i % 2)), PROBE, far_needle()) for i in range(40)]
    assert set(run(tracker, flicker)) == {Phase.PROBE_POSITIONING}
    # Two on, one off, repeatedly: still never three in a row.
    tracker.reset()
    pattern = [True, True, False] * 10
    assert set(run(tracker, [(features(contact=c), PROBE, far_needle()) for c in pattern])) == {
        Phase.PROBE_POSITIONING
    }
    phases = run(tracker, [(features(), PROBE, far_needle())] * 3)
    assert phases[-1] == Phase.ANATOMICAL_SCANNING


def test_phase_never_moves_back_when_signals_are_lost():
    tracker = PhaseTracker()
    run(tracker, [(features(), PROBE, far_needle())] * 3)
    assert tracker.phase == Phase.ANATOMICAL_SCANNING
    phases = run(tracker, [(features(contact=False), PROBE, far_needle())] * 10)
    assert set(phases) == {Phase.ANATOMICAL_SCANNING}


def test_moving_probe_is_not_a_stable_view():
    tracker = PhaseTracker()
    run(tracker, [(features(), PROBE, far_needle())] * 3)
    sweep = [
        (
            features(target_at=(0.0, 0.03)),
            Pose(PROBE.position + [0.0, 0.001 * i, 0.0], DOWN),
            far_needle(),
        )
        for i in range(20)
    ]  # 1 mm per frame = 15 mm/s
    assert set(run(tracker, sweep)) == {Phase.ANATOMICAL_SCANNING}
    jittery = [
        (features(target_at=(0.0, 0.03 + 0.003 * (i % 2))), PROBE, far_needle()) for i in range(20)
    ]
    assert set(run(tracker, jittery)) == {Phase.ANATOMICAL_SCANNING}


def probe_path(velocity, noise_m, n_frames, seed=0):
    """Probe poses moving at ``velocity`` (m/s, 3,) with Gaussian jitter of ``noise_m`` per
    axis and frame (the tracker's noise that a follower arm tracks)."""
    rng = np.random.default_rng(seed)
    steps = np.arange(n_frames)[:, None] * DT * np.asarray(velocity, float)
    jitter = rng.normal(0.0, noise_m, (n_frames, 3))
    return [Pose(PROBE.position + d, DOWN) for d in steps + jitter]


def test_a_held_probe_jittering_like_the_tracker_is_a_stable_view():
    """A held probe with 0.15 mm of jitter per axis and frame: a one-frame difference is
    0.15·√2·√3 ≈ 0.37 mm in 3-D, 5.5 mm/s at 15 Hz, above the 4 mm/s limit on most frames,
    so a one-frame speed would never give 5 stable frames in a row. Over the 5-frame window
    the net speed is ≈ 0.37 mm / 0.33 s ≈ 1.1 mm/s. A probe still sweeping at 10 mm/s with
    the same jitter (net ≈ 10 mm/s) is not accepted."""
    frames_needed = PhaseTrackerConfig().view_frames
    held = probe_path([0.0, 0.0, 0.0], 0.15e-3, 40)
    positions = np.array([p.position for p in held])
    one_frame = np.linalg.norm(np.diff(positions, axis=0), axis=1) / DT
    assert np.mean(one_frame > PhaseTrackerConfig().max_probe_speed) > 0.5
    tracker = PhaseTracker()
    run(tracker, [(features(), PROBE, far_needle())] * 3)
    phases = run(tracker, [(features(target_at=(0.0, 0.03)), p, far_needle()) for p in held])
    assert Phase.NEEDLE_ALIGNMENT in phases[: 3 * frames_needed]

    tracker.reset()
    run(tracker, [(features(), PROBE, far_needle())] * 3)
    sweeping = probe_path([0.0, 0.01, 0.0], 0.15e-3, 40)
    phases = run(tracker, [(features(target_at=(0.0, 0.03)), p, far_needle()) for p in sweeping])
    assert set(phases) == {Phase.ANATOMICAL_SCANNING}


def test_an_off_centre_target_is_not_the_target_plane():
    """A target 3 mm off the centre line is not accepted (the needle's entry would come 3 mm
    closer to the probe housing); within 1.5 mm it is."""
    tracker = PhaseTracker()
    run(tracker, [(features(), PROBE, far_needle())] * 3)
    assert set(run(tracker, [(features(target_at=(0.003, 0.03)), PROBE, far_needle())] * 20)) == {
        Phase.ANATOMICAL_SCANNING
    }
    run(tracker, [(features(target_at=(0.0014, 0.03)), PROBE, far_needle())] * 6)
    assert tracker.phase == Phase.NEEDLE_ALIGNMENT


def reach_alignment(tracker):
    run(tracker, [(features(), PROBE, far_needle())] * 3)
    run(tracker, [(features(target_at=(0.0, 0.03)), PROBE, far_needle())] * 6)
    assert tracker.phase == Phase.NEEDLE_ALIGNMENT


def test_insertion_needs_the_needle_in_the_image_plane_at_the_entry():
    tracker = PhaseTracker()
    reach_alignment(tracker)
    seen = features(target_at=(0.0, 0.03))
    not_yet = [
        needle_pose(ENTRY + [0.01, 0.0, 0.0]),  # 10 mm from the entry
        needle_pose(ENTRY + [0.0, 0.004, 0.0]),  # 4 mm out of the image plane
        needle_pose(ENTRY, tilt_out_of_plane=np.deg2rad(10)),  # axis tilted out of plane
    ]
    for needle in not_yet:
        assert set(run(tracker, [(seen, PROBE, needle)] * 5)) == {Phase.NEEDLE_ALIGNMENT}
    phases = run(tracker, [(seen, PROBE, needle_pose(ENTRY + [0.001, 0.0005, 0.0]))] * 3)
    assert phases[-1] == Phase.NEEDLE_INSERTION


def test_reset_returns_to_the_start():
    tracker = PhaseTracker()
    reach_alignment(tracker)
    tracker.reset()
    assert tracker.phase == Phase.PROBE_POSITIONING


def test_bad_config_and_dt_are_rejected():
    with pytest.raises(ValueError, match="contact_frames"):
        PhaseTrackerConfig(contact_frames=0)
    with pytest.raises(ValueError, match="max_plane_angle"):
        PhaseTrackerConfig(max_plane_angle=float("nan"))
    with pytest.raises(ValueError, match="dt"):
        PhaseTracker().update(features(), PROBE, far_needle(), ENTRY, 0.0)


def test_the_view_check_reports_what_failed():
    """`last_view_check` holds the quantities the stable-view test compared: a target 3 mm
    off the centre line on a still probe fails on its offset alone."""
    tracker = PhaseTracker()
    assert tracker.last_view_check is None
    run(tracker, [(features(), PROBE, far_needle())] * 3)
    run(tracker, [(features(target_at=(0.003, 0.03)), PROBE, far_needle())] * 3)
    check = tracker.last_view_check
    assert check.visible and not check.stable
    assert check.offset == pytest.approx(0.003)
    assert check.speed == 0.0 and check.jitter == 0.0
    tracker.reset()
    assert tracker.last_view_check is None
