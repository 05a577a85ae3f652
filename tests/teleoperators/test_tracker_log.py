"""Tracker logs: written frame by frame, replayed on a clock, malformed files named."""

import numpy as np
import pytest

from lerobot_daiss.teleoperators.ndi_tracker import (
    NAN_POSITION,
    NAN_QUATERNION,
    ToolPose,
    TrackerReading,
)
from lerobot_daiss.teleoperators.tracker_log import (
    ReplayTracker,
    TrackerLogWriter,
    read_tracker_log,
)

Q = np.array([1.0, 0.0, 0.0, 0.0])


def reading(frame, x, needle_visible=True):
    probe = ToolPose(np.array([x, 0.0, -1.0]), Q, True, frame, 0.0)
    needle = (
        ToolPose(np.array([0.1, x, -1.0]), Q, True, frame, 0.0)
        if needle_visible
        else ToolPose(NAN_POSITION, NAN_QUATERNION, False, frame, 0.0)
    )
    return TrackerReading({"probe": probe, "needle": needle}, True, None, 0)


def test_round_trip_keeps_new_frames_only_and_replays_in_time(tmp_path):
    path = tmp_path / "log.jsonl"
    log = TrackerLogWriter(path)
    log.write(10.0, reading(0, 0.0))
    log.write(10.01, reading(0, 0.0))  # repeated frame: not written
    log.write(10.1, reading(1, 0.01, needle_visible=False))
    log.write(10.2, reading(2, 0.02))
    log.close()
    times, samples = read_tracker_log(path)
    np.testing.assert_allclose(times, [0.0, 0.1, 0.2])
    assert not samples[1]["needle"].visible

    replay = ReplayTracker(path, ["probe", "needle"])
    first = replay.latest(100.0)
    assert first.tools["probe"].frame_number == 0 and first.tools["probe"].timestamp_s == 100.0
    mid = replay.latest(100.15)
    assert mid.tools["probe"].position_m[0] == pytest.approx(0.01)
    assert not mid.tools["needle"].visible
    assert not replay.finished
    end = replay.latest(101.0)
    assert end.tools["needle"].visible and end.tools["needle"].timestamp_s == pytest.approx(100.2)
    assert replay.finished


@pytest.mark.parametrize(
    "content, message",
    [
        ("not json\n", ":1: not a tracker log line"),
        ('{"t": 0, "tools": {"probe": {"p": [1, 2], "q": [1, 0, 0, 0], "frame": 0}}}\n', ":1:"),
        ('{"t": 1, "tools": {}}\n{"t": 0, "tools": {}}\n', ":2: time 0.0 goes backwards"),
        ("", "empty"),
    ],
)
def test_malformed_logs_are_named(tmp_path, content, message):
    path = tmp_path / "bad.jsonl"
    path.write_text(content)
    with pytest.raises(ValueError, match=message):
        read_tracker_log(path)


def test_missing_log_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"missing\.jsonl"):
        ReplayTracker(tmp_path / "missing.jsonl", ["probe"])
