"""The DAISS view of a running follower, streamed while LeRobot's loops drive it
(``--robot.live_view=true`` with ``lerobot-record``, ``lerobot-teleoperate``,
``lerobot-rollout``).

`DaissFollower` opens a `LiveView` at connect when its config asks for one and hands it each
frame it observes (`LiveView.log_observation`) and each command it queues
(`LiveView.log_action`); with the flag off it never imports this module, so Rerun is not
loaded and a frame costs nothing.

One Rerun recording per episode, begun whenever the follower's command pipeline is built
anew (a simulated procedure starts, the arms get a new calibration), with that episode's
scene: ``frame_index`` counts the frames observed since, ``timestamp`` is the follower's
clock since (simulated time in sim, s). The counters the command path keeps (control ticks
the collision gate held an arm, commands the workspace box clamped) and the follower's
rejected actions are logged after each command, as series and as events.

Where it goes (`DaissFollowerConfig`): Rerun's web viewer and gRPC server, run as a child
process listening on ``live_view_address`` — 127.0.0.1 unless the user names another
address, since ultrasound images are patient data — until the robot disconnects; or, with
``live_view_rrd_dir``, ``<dir>/episode_<k>.rrd`` per episode and no server.
"""

from __future__ import annotations

import logging
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import rerun as rr
from rerun.sinks import LogSinkLike

from lerobot_daiss import features
from lerobot_daiss.control import DualArmCommandPipeline
from lerobot_daiss.viz.episode_recording import EpisodeRecording
from lerobot_daiss.viz.scene import SceneGeometry
from lerobot_daiss.viz.viewer import local_address, start_viewer, stop_viewer

if TYPE_CHECKING:
    from lerobot_daiss.robots.daiss_follower import DaissFollower
    from lerobot_daiss.robots.follower_backend import FollowerBackend, FollowerFrame

logger = logging.getLogger(__name__)

APPLICATION_ID = "daiss-live"


def running_pipeline(backend: FollowerBackend) -> DualArmCommandPipeline:
    """The command pipeline a follower backend runs: its simulation's, or its control loop's
    on the real arms."""
    sim = getattr(backend, "sim", None)
    return sim.pipeline if sim is not None else backend.loop.pipeline


def follower_scene(follower: DaissFollower) -> SceneGeometry:
    """The scene of the follower's current episode. In sim, the simulation's own (this
    episode's phantom); on the arms, the control loop's pipeline with the calibration's
    ``fr3_T_panda`` and the phantom at its nominal place (its pose is not measured)."""
    backend = follower.backend
    sim = getattr(backend, "sim", None)
    if sim is not None:
        return SceneGeometry.from_simulation(sim)
    return SceneGeometry.from_pipeline(
        backend.loop.pipeline, follower.base_to_base.fr3_T_panda, backend.monitor.imaging
    )


class LiveView:
    """Streams ``follower``'s frames as the DAISS view; ``episode_sinks(k)``: where the
    recording of episode *k* goes; ``server``: the viewer process to stop at `close`."""

    def __init__(
        self,
        follower: DaissFollower,
        episode_sinks: Callable[[int], list[LogSinkLike]],
        server: subprocess.Popen | None = None,
    ):
        self.follower = follower
        self.episode_sinks = episode_sinks
        self.server = server
        self.episode: EpisodeRecording | None = None
        self._pipeline: DualArmCommandPipeline | None = None
        self._frames = 0
        self._start_s = 0.0
        self._rejected_before = 0

    @classmethod
    def start(cls, follower: DaissFollower) -> LiveView:
        """The live view ``follower.config`` asks for: a file per episode, or Rerun's servers
        listening on ``live_view_address``."""
        config = follower.config
        if config.live_view_rrd_dir is not None:
            directory = Path(config.live_view_rrd_dir)
            directory.mkdir(parents=True, exist_ok=True)
            logger.info("%s: live view written to %s/episode_<k>.rrd", follower, directory)
            return cls(follower, lambda k: [rr.FileSink(directory / f"episode_{k}.rrd")])
        server, url = start_viewer(
            "--serve-web",
            f"--web-viewer-port={config.live_view_web_port}",
            port=config.live_view_grpc_port,
            bind=config.live_view_address,
        )
        logger.info(
            "%s: live view at http://%s:%d/?url=%s (listening on %s)",
            follower,
            local_address(config.live_view_address),
            config.live_view_web_port,
            url,
            config.live_view_address,
        )
        return cls(follower, lambda k: [rr.GrpcSink(url)], server)

    def log_observation(self, frame: FollowerFrame) -> None:
        """One observed frame: state, images; a new recording if the pipeline is new."""
        pipeline = running_pipeline(self.follower.backend)
        if pipeline is not self._pipeline:
            self._begin_episode(frame, pipeline)
        self.episode.view.log_frame(
            self._frames, frame.time_s - self._start_s, frame.state, images=frame.images
        )
        self._frames += 1

    def log_action(self, action: np.ndarray) -> None:
        """The command queued for the last observed frame (`features.action_names` order,
        after the workspace clamp) and the safety counters after it."""
        if self.episode is None:
            return
        view = self.episode.view
        view.log_action(action)
        view.log_safety_counts(
            {
                "commands_blocked": self._pipeline.gate.blocked_count,
                "commands_clamped": self._pipeline.clamped_commands,
                "actions_rejected": self.follower.rejected_actions - self._rejected_before,
            }
        )

    def _begin_episode(self, frame: FollowerFrame, pipeline: DualArmCommandPipeline) -> None:
        if self.episode is not None:
            self.episode.close()
        self._pipeline = pipeline
        self._frames, self._start_s = 0, frame.time_s
        self._rejected_before = self.follower.rejected_actions
        self.episode = EpisodeRecording(
            APPLICATION_ID,
            f"{self.follower} episode {frame.episode}",
            self.episode_sinks(frame.episode),
            follower_scene(self.follower),
            [camera for camera in features.IMAGE_KEYS if camera in frame.images],
        )

    def close(self) -> None:
        """End the episode's recording and stop the viewer process, if any."""
        if self.episode is not None:
            self.episode.close()
            self.episode = None
        if self.server is not None:
            stop_viewer(self.server)
            self.server = None
