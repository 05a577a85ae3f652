"""DaissFollowerConfig and its backend sections: what each backend requires, said clearly.

Parsing the flags and refusing the settings of a backend not selected: test_backend_sections.
"""

import pytest
from lerobot.cameras.opencv import OpenCVCameraConfig

from lerobot_daiss.procedure_monitor import MonitorConfig
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig
from lerobot_daiss.robots.franka.config_franka_follower_backend import FrankaFollowerConfig

ARMS = {
    "probe_arm": FrankaArmConfig(ip="172.16.0.2"),
    "needle_arm": FrankaArmConfig(ip="172.16.1.2", model="panda"),
}


def test_the_sim_backend_refuses_cameras_it_would_not_use():
    cameras = {"ultrasound": OpenCVCameraConfig(index_or_path=0, width=64, height=48, fps=30)}
    with pytest.raises(ValueError, match=r"--robot\.franka\.cameras set for backend=franka"):
        DaissFollowerConfig(franka=FrankaFollowerConfig(cameras=cameras))


def test_franka_config_errors_are_clear():
    with pytest.raises(ValueError, match=r"needs --robot\.franka\.probe_arm\.ip"):
        DaissFollowerConfig(backend="franka")
    with pytest.raises(ValueError, match="camera named 'ultrasound'"):
        DaissFollowerConfig(backend="franka", franka=FrankaFollowerConfig(**ARMS))
    no_fps = {"ultrasound": OpenCVCameraConfig(index_or_path=0, width=64, height=48)}
    with pytest.raises(ValueError, match="camera 'ultrasound' needs its fps"):
        FrankaFollowerConfig(cameras=no_fps)
    with pytest.raises(ValueError, match="must be ≥ command_rate_hz"):
        FrankaFollowerConfig(control_rate_hz=10.0, command_rate_hz=15.0)
    with pytest.raises(ValueError, match="backend must be one of"):
        DaissFollowerConfig(backend="ros")


def test_sim_config_errors_are_clear():
    with pytest.raises(ValueError, match="seed must be an integer"):
        SimFollowerConfig(seed=-1)


def test_the_monitor_settings_reach_the_franka_procedure_monitor():
    """The franka backend builds its `ProcedureMonitor` from ``--robot.franka.monitor``."""
    from lerobot_daiss.robots.franka.franka_follower_backend import FrankaFollowerBackend

    monitor = MonitorConfig()
    monitor.tracker.contact_frames = 7
    ultrasound = OpenCVCameraConfig(index_or_path=0, width=64, height=48, fps=30)
    config = FrankaFollowerConfig(**ARMS, cameras={"ultrasound": ultrasound}, monitor=monitor)
    backend = FrankaFollowerBackend(config)
    assert backend.monitor.config is monitor and backend.monitor.tracker.config.contact_frames == 7
