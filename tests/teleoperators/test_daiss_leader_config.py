"""DaissLeaderConfig and its backend sections: what each backend requires, said clearly.

Parsing the flags and refusing the settings of a backend not selected:
tests/robots/test_backend_sections.py.
"""

import pytest

from lerobot_daiss.teleoperators.config_daiss_leader import (
    DaissLeaderConfig,
    NDILeaderConfig,
    SimLeaderConfig,
)
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTrackerConfig


def test_leader_config_errors_are_clear():
    with pytest.raises(ValueError, match=r"--teleop\.ndi\.serial_port"):
        DaissLeaderConfig(backend="ndi", ndi=NDILeaderConfig(rom_files=["a.rom", "b.rom"]))
    with pytest.raises(ValueError, match=r"one ROM file per tool .*--teleop\.ndi\.rom_files"):
        DaissLeaderConfig(
            backend="ndi", ndi=NDILeaderConfig(serial_port="/dev/ttyUSB0", rom_files=["a.rom"])
        )
    with pytest.raises(ValueError, match=r"--teleop\.replay\.path"):
        DaissLeaderConfig(backend="replay")
    with pytest.raises(ValueError, match="silence_timeout_s must be a positive number"):
        NDILeaderConfig(silence_timeout_s=0.0)
    with pytest.raises(ValueError, match=r"tracker\.tool_names"):
        SimLeaderConfig(tracker=SimulatedTrackerConfig(tool_names=("needle", "probe")))
    with pytest.raises(ValueError, match="rotation matrix"):
        DaissLeaderConfig(probe_tracker_to_base=[1, 0, 0, 0, 1, 0, 0, 0, -1])
    with pytest.raises(ValueError, match="backend must be one of"):
        DaissLeaderConfig(backend="joystick")
