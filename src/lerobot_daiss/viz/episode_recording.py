"""One Rerun recording of one DAISS episode: a recording stream on the sinks it is given, the
DAISS layout with events (`daiss_blueprint` with ``events=True``) and a `DaissFrameLogger`
that has drawn the episode's static scene. Evaluation rollouts (`viz.rollout_recorder`) and
live followers (`viz.live_view`) open one per episode."""

from __future__ import annotations

from collections.abc import Sequence

import rerun as rr
from rerun.sinks import LogSinkLike

from lerobot_daiss.viz.blueprint import daiss_blueprint
from lerobot_daiss.viz.frame_logger import DaissFrameLogger
from lerobot_daiss.viz.scene import SceneGeometry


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
        self.recording = rr.RecordingStream(application_id)
        self.recording.set_log_time_enabled(False)
        self.recording.set_sinks(*sinks, default_blueprint=daiss_blueprint(cameras, fps, True))
        self.recording.send_recording_name(name)
        self.view = DaissFrameLogger(self.recording, scene)
        self.view.log_static()

    def close(self) -> None:
        """Send everything logged and release the sinks (a file sink's file is complete)."""
        self.recording.flush()
        self.recording.disconnect()
