"""Tracker logs: every new tracker frame as one JSON line, and their replay.

A line is ``{"t": s, "tools": {name: {"p": [x, y, z] | null, "q": [qw, qx, qy, qz] | null,
"frame": n}}}``: time (s, from the first line's clock), position (m) and scalar-first
quaternion in the tracker frame, null while the tool was not visible. `TrackerLogWriter`
writes what a `DaissLeader` read (``--teleop.log_path``); `ReplayTracker` plays a log back
in real time (``--teleop.backend=replay``) as if the tracker were there.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from lerobot_daiss.teleoperators.ndi_tracker import (
    NAN_POSITION,
    NAN_QUATERNION,
    NO_SAMPLE,
    ToolPose,
    TrackerReading,
)


class TrackerLogWriter:
    """Appends each reading's new frames to a JSON-lines file, flushed per line."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("w")
        self._last_frames: dict[str, int] = {}

    def write(self, time_s: float, reading: TrackerReading) -> None:
        tools = {}
        for name, tool in reading.tools.items():
            if tool.frame_number < 0 or self._last_frames.get(name) == tool.frame_number:
                continue
            self._last_frames[name] = tool.frame_number
            tools[name] = {
                "p": tool.position_m.tolist() if tool.visible else None,
                "q": tool.quaternion_wxyz.tolist() if tool.visible else None,
                "frame": int(tool.frame_number),
            }
        if tools:
            self._file.write(json.dumps({"t": float(time_s), "tools": tools}) + "\n")
            self._file.flush()

    def close(self) -> None:
        self._file.close()


def read_tracker_log(path: str | Path) -> tuple[np.ndarray, list[dict[str, ToolPose]]]:
    """Times (s, from 0) and per-line tool samples; ValueError naming the file and line for
    anything malformed, FileNotFoundError for a missing file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"tracker log not found: {path}")
    times, samples = [], []
    with path.open() as f:
        for number, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                t = float(record["t"])
                tools = {name: _tool_pose(s) for name, s in record["tools"].items()}
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{path}:{number}: not a tracker log line ({exc})") from None
            if times and not t >= times[-1]:
                raise ValueError(f"{path}:{number}: time {t} goes backwards")
            times.append(t)
            samples.append(tools)
    if not times:
        raise ValueError(f"{path}: the tracker log is empty")
    return np.asarray(times) - times[0], samples


def _tool_pose(sample: dict) -> ToolPose:
    if sample["p"] is None:
        return ToolPose(NAN_POSITION, NAN_QUATERNION, False, int(sample["frame"]), math.nan)
    position = np.asarray(sample["p"], dtype=float)
    quat = np.asarray(sample["q"], dtype=float)
    if position.shape != (3,) or quat.shape != (4,):
        raise ValueError(f"pose needs 3 + 4 numbers, got {position.shape} and {quat.shape}")
    visible = bool(np.isfinite(position).all() and np.isfinite(quat).all())
    return ToolPose(position, quat, visible, int(sample["frame"]), math.nan)


class ReplayTracker:
    """Plays a tracker log back against a clock: `latest(now_s)` is what the tracker would
    have reported ``now_s - start`` seconds into the recording, with sample times on that
    clock. After the last line the tools keep their last samples, which then go stale."""

    def __init__(self, path: str | Path, tool_names: list[str]):
        self.path = Path(path)
        self._times, self._samples = read_tracker_log(self.path)
        self._start_s: float | None = None
        self._index = -1
        self._tools = dict.fromkeys(tool_names, NO_SAMPLE)

    @property
    def finished(self) -> bool:
        return self._index == len(self._times) - 1

    def latest(self, now_s: float) -> TrackerReading:
        if self._start_s is None:
            self._start_s = now_s
        elapsed = now_s - self._start_s
        while self._index + 1 < len(self._times) and self._times[self._index + 1] <= elapsed:
            self._index += 1
            stamp = self._start_s + float(self._times[self._index])
            for name, tool in self._samples[self._index].items():
                if name in self._tools:
                    self._tools[name] = replace(tool, timestamp_s=stamp)
        return TrackerReading(dict(self._tools), True, None, 0)
