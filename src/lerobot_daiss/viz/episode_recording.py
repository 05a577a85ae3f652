"""One Rerun recording of one DAISS episode: a recording stream on the sinks it is given, the
DAISS layout with events (`daiss_blueprint` with ``events=True``) and a `DaissFrameLogger`
that has drawn the episode's static scene. Evaluation rollouts (`viz.rollout_recorder`) and
live followers (`viz.live_view`) open one per episode."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import timedelta

import rerun as rr
from rerun.sinks import LogSinkLike

from lerobot_daiss.viz.blueprint import daiss_blueprint
from lerobot_daiss.viz.frame_logger import DaissFrameLogger
from lerobot_daiss.viz.scene import SceneGeometry

FILE_BATCHING = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=10))
"""Rerun's chunking of a recording written only to files: a chunk holds an entity's rows of
up to 10 s (what a killed process can lose) or 2 MiB, not of Rerun's default 200 ms; at
≈ 2 kB a chunk, 200 ms chunks were a third of a rollout's file."""


def batcher_config(sinks: Sequence[LogSinkLike]) -> rr.ChunkBatcherConfig | None:
    """`FILE_BATCHING` when every sink is a file; None (Rerun's default, which shows frames
    in a viewer as they come) otherwise."""
    return FILE_BATCHING if all(isinstance(sink, rr.FileSink) for sink in sinks) else None


class EpisodeRecording:
    """The recording of one episode, named ``name`` (Rerun's recording name), on ``sinks``.

    ``view`` logs its frames; ``cameras`` get an image view each; ``fps``: the rate the viewer
    plays ``frame_index`` at.
    """

    def __init__(
        self,
        application_id: str,
        name: str,
        sinks: Sequence[LogSinkLike],
        scene: SceneGeometry,
        cameras: Sequence[str],
        fps: float | None = None,
    ):
        self.recording = rr.RecordingStream(application_id, batcher_config=batcher_config(sinks))
        self.recording.set_log_time_enabled(False)
        self.recording.set_sinks(*sinks, default_blueprint=daiss_blueprint(cameras, fps, True))
        self.recording.send_recording_name(name)
        self.view = DaissFrameLogger(self.recording, scene)
        self.view.log_static()

    def close(self) -> None:
        """Send everything logged and release the sinks (a file sink's file is complete)."""
        self.recording.flush()
        self.recording.disconnect()
