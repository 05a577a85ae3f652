import math

import numpy as np
import pytest

from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.teleoperators.ndi_tracker import TrackerReading
from lerobot_daiss.teleoperators.simulated_tracker import (
    SimulatedTracker,
    SimulatedTrackerConfig,
)

QUAT = quaternion.from_matrix(np.eye(3))
PROBE = Pose(np.array([0.1, -0.2, -1.0]), QUAT)
NEEDLE = Pose(np.array([-0.1, 0.0, -1.1]), np.array([0.0, 1.0, 0.0, 0.0]))
STILL = {"probe": PROBE, "needle": NEEDLE}
QUIET = {"position_noise_m": 0.0, "orientation_noise_rad": 0.0}


def poll(tracker, rate_hz, duration_s, poses=STILL):
    """Readings of a loop at ``rate_hz`` for ``duration_s`` (clock from 0)."""
    return [tracker.update(i / rate_hz, poses) for i in range(round(duration_s * rate_hz))]


def new_frames(readings, tool="probe"):
    """The first reading of every new frame of ``tool``, in order."""
    out, last = [], -1
    for reading in readings:
        sample = reading.tools[tool]
        if sample.frame_number != last:
            out.append(sample)
            last = sample.frame_number
    return out


def test_no_sample_until_the_first_frame_arrives():
    tracker = SimulatedTracker(SimulatedTrackerConfig(latency_s=0.03))
    reading = tracker.update(5.0, STILL)
    assert isinstance(reading, TrackerReading)
    assert reading.healthy and reading.error is None and reading.repeated_samples_dropped == 0
    for sample in reading.tools.values():
        assert sample.frame_number == -1 and not sample.visible
        assert np.isnan(sample.position_m).all() and np.isnan(sample.quaternion_wxyz).all()
    assert tracker.update(5.029, STILL).tools["probe"].frame_number == -1
    assert tracker.update(5.03, STILL).tools["probe"].frame_number == 0
    assert tracker.latest() is tracker.update(5.03, STILL)


def test_new_frames_only_at_the_tracker_rate_with_consecutive_numbers():
    config = SimulatedTrackerConfig(rate_hz=60.0, latency_s=0.02)
    tracker = SimulatedTracker(config)
    frames = new_frames(poll(tracker, 240.0, 2.0))
    numbers = [f.frame_number for f in frames]
    assert numbers == list(range(len(numbers)))
    assert 117 <= len(numbers) <= 120
    # frame k is measured at k / rate and arrives latency later (host clock)
    stamps = np.array([f.timestamp_s for f in frames])
    np.testing.assert_allclose(stamps, np.arange(len(frames)) / 60.0 + 0.02, atol=1e-9)
    assert tracker.frames_measured == 120


def test_a_slow_caller_sees_jumping_frame_numbers_and_the_same_frames():
    config = SimulatedTrackerConfig(rate_hz=60.0, seed=7)
    fast = {f.frame_number: f for f in new_frames(poll(SimulatedTracker(config), 600.0, 1.0))}
    slow = new_frames(poll(SimulatedTracker(config), 25.0, 1.0))
    numbers = np.array([f.frame_number for f in slow])
    assert np.all(np.diff(numbers) >= 2)  # 25 Hz polling of a 60 Hz tracker
    for frame in slow:  # frame k does not depend on the caller's rate
        np.testing.assert_array_equal(frame.position_m, fast[frame.frame_number].position_m)
        np.testing.assert_array_equal(
            frame.quaternion_wxyz, fast[frame.frame_number].quaternion_wxyz
        )


def test_jitter_statistics_match_the_configuration():
    config = SimulatedTrackerConfig(
        position_noise_m=0.25e-3, orientation_noise_rad=math.radians(0.05), seed=3
    )
    frames = new_frames(poll(SimulatedTracker(config), 60.0, 100.0))
    positions = np.array([f.position_m for f in frames])
    quats = np.array([f.quaternion_wxyz for f in frames])
    error = positions - PROBE.position
    assert len(frames) == 5999  # the last frame is still in flight (latency)
    np.testing.assert_allclose(np.sqrt((error**2).sum(axis=1).mean()), 0.25e-3, rtol=0.04)
    np.testing.assert_allclose(error.std(axis=0), 0.25e-3 / math.sqrt(3), rtol=0.06)
    np.testing.assert_allclose(error.mean(axis=0), 0.0, atol=1e-5)
    angles = quaternion.angle_between(quats, PROBE.quat)
    np.testing.assert_allclose(np.sqrt((angles**2).mean()), math.radians(0.05), rtol=0.04)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=1), 1.0, atol=1e-12)
    assert np.all(quats[:, 0] >= 0.0)


def test_noise_free_tracker_reports_the_true_pose_of_each_tool():
    reading = poll(SimulatedTracker(SimulatedTrackerConfig(latency_s=0.0, **QUIET)), 60, 0.1)
    for name, pose in STILL.items():
        np.testing.assert_allclose(reading[-1].tools[name].position_m, pose.position)
        np.testing.assert_allclose(reading[-1].tools[name].quaternion_wxyz, pose.quat)


def test_latency_delays_a_step_of_the_true_pose():
    tracker = SimulatedTracker(SimulatedTrackerConfig(latency_s=0.05, **QUIET))
    moved = {"probe": Pose(PROBE.position + [0.01, 0.0, 0.0], QUAT), "needle": NEEDLE}
    seen_at = None
    for i in range(1000):
        t = i / 1000.0
        reading = tracker.update(t, STILL if t < 0.5 else moved)
        if seen_at is None and reading.tools["probe"].position_m[0] > PROBE.position[0] + 0.005:
            seen_at = t
    # frames are measured at k/60: the first at or after 0.5 s is frame 30 (0.5 s)
    assert seen_at == pytest.approx(0.55, abs=1.5e-3)


def test_dropouts_report_nan_and_invisible_for_their_duration():
    config = SimulatedTrackerConfig(
        dropout_probability=0.02, dropout_duration_s=(0.1, 0.2), latency_s=0.0, seed=11
    )
    frames = new_frames(poll(SimulatedTracker(config), 60.0, 60.0))
    visible = np.array([f.visible for f in frames])
    assert 0.05 < 1.0 - visible.mean() < 0.5
    for frame in frames:
        assert np.isnan(frame.position_m).all() == (not frame.visible)
        assert np.isnan(frame.quaternion_wxyz).all() == (not frame.visible)
    # lengths of the invisible runs, in frames: 0.1–0.2 s at 60 Hz (or merged runs)
    edges = np.flatnonzero(np.diff(np.concatenate(([1], visible.astype(int), [1]))))
    runs = edges[1::2] - edges[::2]
    assert runs.min() >= 6 and np.median(runs) <= 13
    # a dropout hides one tool; the other one is drawn independently
    needle = np.array(
        [f.visible for f in new_frames(poll(SimulatedTracker(config), 60, 60), "needle")]
    )
    assert not np.array_equal(visible, needle)


def test_a_tool_out_of_view_is_invisible():
    tracker = SimulatedTracker(SimulatedTrackerConfig(latency_s=0.0))
    reading = tracker.update(0.0, {"probe": PROBE, "needle": None})
    assert reading.tools["probe"].visible and not reading.tools["needle"].visible
    assert np.isnan(reading.tools["needle"].position_m).all()
    assert reading.tools["needle"].frame_number == 0


def test_same_seed_same_readings_other_seed_other_readings():
    def run(seed):
        config = SimulatedTrackerConfig(dropout_probability=0.05, seed=seed)
        return np.array([f.position_m for f in new_frames(poll(SimulatedTracker(config), 90, 3))])

    np.testing.assert_array_equal(run(4), run(4))
    assert not np.allclose(run(4), run(5), equal_nan=True)


def test_reset_restarts_the_clock_and_can_reseed():
    tracker = SimulatedTracker(SimulatedTrackerConfig(latency_s=0.0, seed=1))
    first = tracker.update(10.0, STILL).tools["probe"]
    tracker.update(11.0, STILL)
    tracker.reset()  # the clock may go back after a reset
    again = tracker.update(0.0, STILL).tools["probe"]
    assert again.frame_number == 0
    np.testing.assert_array_equal(again.position_m, first.position_m)
    tracker.reset(seed=2)
    assert tracker.config.seed == 2
    assert not np.array_equal(
        tracker.update(0.0, STILL).tools["probe"].position_m, first.position_m
    )


@pytest.mark.parametrize(
    "bad",
    [
        {"rate_hz": 0.0},
        {"rate_hz": math.inf},
        {"position_noise_m": -1e-3},
        {"orientation_noise_rad": math.nan},
        {"latency_s": -0.01},
        {"dropout_probability": 1.5},
        {"dropout_duration_s": (0.2, 0.1)},
        {"dropout_duration_s": (0.0, 0.1)},
        {"seed": -1},
        {"seed": 1.5},
        {"tool_names": ("probe", "probe")},
        {"tool_names": ()},
    ],
)
def test_config_validation(bad):
    with pytest.raises(ValueError):
        SimulatedTrackerConfig(**bad)


def test_update_rejects_bad_input_and_keeps_its_state():
    tracker = SimulatedTracker()
    tracker.update(1.0, STILL)
    with pytest.raises(ValueError, match="non-decreasing"):
        tracker.update(0.5, STILL)
    with pytest.raises(ValueError, match="missing"):
        tracker.update(1.1, {"probe": PROBE})
    with pytest.raises(ValueError, match="unknown"):
        tracker.update(1.1, {**STILL, "pointer": PROBE})
    with pytest.raises(ValueError, match="true pose of needle"):
        tracker.update(1.1, {"probe": PROBE, "needle": Pose(np.full(3, np.nan), QUAT)})
    assert tracker.update(1.1, STILL).tools["probe"].frame_number >= 0
