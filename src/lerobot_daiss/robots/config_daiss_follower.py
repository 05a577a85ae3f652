"""Configuration of the DAISS follower: the FR3 with the probe and the Panda with the needle.

``--robot.type=daiss_follower --robot.backend=sim`` runs the embedded MuJoCo system, set with
``--robot.sim.*`` (`SimFollowerConfig`); ``--robot.backend=franka`` the real arms and LeRobot
cameras, set with ``--robot.franka.*`` (`FrankaFollowerConfig`). A setting of the backend not
selected is an error, not silently ignored. Importing this module does not import MuJoCo.

``--robot.live_view=true`` streams the DAISS 3-D view (`lerobot_daiss.viz.live_view`) while
``lerobot-record``, ``lerobot-teleoperate`` or ``lerobot-rollout`` run. Ultrasound images are
patient data: its servers listen on 127.0.0.1 (this machine only) unless
``--robot.live_view_address`` names another address.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig

from lerobot_daiss.robots.backend_sections import check_unselected
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.franka.config_franka_follower_backend import FrankaFollowerConfig

BACKENDS = ("sim", "franka")


@RobotConfig.register_subclass("daiss_follower")
@dataclass
class DaissFollowerConfig(RobotConfig):
    backend: str = "sim"
    """``sim`` (MuJoCo, no hardware) or ``franka`` (FR3 through franky, Panda through
    panda-python)."""
    sim: SimFollowerConfig = field(default_factory=SimFollowerConfig)
    """The ``sim`` backend: seeds, episodes and the simulated system."""
    franka: FrankaFollowerConfig = field(default_factory=FrankaFollowerConfig)
    """The ``franka`` backend: arms, cameras, command path, monitor, calibration."""
    live_view: bool = False
    """Stream the DAISS 3-D view to Rerun, one recording per episode: by default to Rerun's
    web viewer (``live_view_web_port``) and gRPC server (``live_view_grpc_port``, for a native
    viewer: ``rerun --connect rerun+http://127.0.0.1:9876/proxy``), run while the robot is
    connected. Off: Rerun is not imported and frames cost nothing."""
    live_view_address: str = "127.0.0.1"
    """Address the live view's servers listen on. Ultrasound images are patient data: the
    default serves this machine only (forward the ports over SSH to look from another); name
    another address, e.g. ``0.0.0.0``, only on a network trusted with them."""
    live_view_grpc_port: int = 9876
    live_view_web_port: int = 9090
    live_view_rrd_dir: str | None = None
    """Write each episode's live view to ``<dir>/episode_<k>.rrd`` instead of serving it
    (nothing listens)."""

    def __post_init__(self):
        super().__post_init__()
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.live_view_rrd_dir is not None and not self.live_view:
            raise ValueError("live_view_rrd_dir is a setting of the live view: add live_view=true")
        check_unselected("robot", self.backend, {"sim": self.sim, "franka": self.franka})
        if self.backend == "franka":
            self.franka.check_complete()
