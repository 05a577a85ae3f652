"""The driver for each Franka model: franky for the FR3, panda-python for the Panda."""

from __future__ import annotations

from lerobot_daiss.robots.franka.arm_driver import ArmDriver
from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig
from lerobot_daiss.robots.franka.franky_driver import FrankyArmDriver
from lerobot_daiss.robots.franka.panda_driver import PandaArmDriver

DRIVERS: dict[str, type[ArmDriver]] = {
    driver.model: driver for driver in (FrankyArmDriver, PandaArmDriver)
}
"""Driver class by `FrankaArmConfig.model`."""


def make_arm_driver(config: FrankaArmConfig, name: str) -> ArmDriver:
    """The driver for ``config.model``, named ``name`` (``probe_arm``, ``needle_arm``)."""
    return DRIVERS[config.model](config, name)
