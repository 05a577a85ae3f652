"""Device configs nest their settings per backend, parsed as LeRobot's CLIs parse them.

``--robot.sim.*`` / ``--robot.franka.*`` and ``--teleop.ndi.*`` / ``--teleop.sim.*`` /
``--teleop.replay.*``: a setting of a backend not selected is an error naming the flag, and
the config modules (imported by LeRobot to register the devices) import no MuJoCo.
"""

import subprocess
import sys

import draccus
import pytest
from draccus.utils import ParsingError
from lerobot.cameras.opencv import OpenCVCameraConfig
from lerobot.scripts.lerobot_teleoperate import TeleoperateConfig

from lerobot_daiss.teleoperators.config_daiss_leader import NDILeaderConfig

FRANKA_FLAGS = [
    "--robot.backend=franka",
    "--robot.franka.probe_arm.ip=172.16.0.2",
    "--robot.franka.needle_arm.ip=172.16.1.2",
    "--robot.franka.needle_arm.model=panda",
    "--robot.franka.cameras={ultrasound: {type: opencv, index_or_path: 0, width: 640, "
    "height: 480, fps: 30}}",
]
NDI_FLAGS = [
    "--teleop.backend=ndi",
    "--teleop.ndi.serial_port=/dev/ttyUSB0",
    "--teleop.ndi.rom_files=[probe.rom,needle.rom]",
]


def parse(*flags: str) -> TeleoperateConfig:
    """lerobot-teleoperate's own config, with the DAISS follower and leader."""
    devices = ["--robot.type=daiss_follower", "--teleop.type=daiss_leader"]
    return draccus.parse(TeleoperateConfig, args=[*devices, *flags])


@pytest.mark.parametrize(
    ("module", "heavy"),
    [
        ("lerobot_daiss.robots.config_daiss_follower", {"mujoco", "franky", "panda_py"}),
        ("lerobot_daiss.teleoperators.config_daiss_leader", {"mujoco", "sksurgerynditracker"}),
    ],
)
def test_config_modules_import_neither_mujoco_nor_device_libraries(module, heavy):
    code = (
        f"import sys, {module}; assert not {heavy} & set(sys.modules), {heavy} & set(sys.modules)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_flags_land_in_their_backend_sections():
    sim = parse(
        "--robot.sim.seed=4",
        "--robot.sim.simulation.command_path.max_linear_speed=0.1",
        "--teleop.sim.seed=3",
        "--teleop.sim.tracker.dropout_probability=0.1",
    )
    assert sim.robot.backend == "sim" and sim.robot.sim.seed == 4
    assert sim.robot.sim.simulation.command_path.max_linear_speed == 0.1
    assert sim.teleop.sim.seed == 3 and sim.teleop.sim.tracker.dropout_probability == 0.1

    hardware = parse(
        *FRANKA_FLAGS,
        "--robot.franka.monitor.tracker.contact_frames=5",
        *NDI_FLAGS,
        "--teleop.ndi.silence_timeout_s=0.2",
        "--teleop.scale=0.5",
    )
    franka = hardware.robot.franka
    assert franka.probe_arm.ip == "172.16.0.2" and franka.needle_arm.model == "panda"
    assert isinstance(franka.cameras["ultrasound"], OpenCVCameraConfig)
    assert franka.monitor.tracker.contact_frames == 5
    assert hardware.teleop.ndi == NDILeaderConfig("/dev/ttyUSB0", ["probe.rom", "needle.rom"], 0.2)
    assert hardware.teleop.scale == 0.5

    replay = parse("--teleop.backend=replay", "--teleop.replay.path=log.jsonl")
    assert replay.teleop.replay.path == "log.jsonl"


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (["--robot.franka.monitor.tracker.contact_frames=5"], "--robot.franka.monitor.tracker"),
        (["--robot.franka.probe_arm.ip=172.16.0.2"], "--robot.franka.probe_arm set for"),
        (["--robot.franka.control_rate_hz=500"], "--robot.franka.control_rate_hz set for"),
        ([*FRANKA_FLAGS, "--robot.sim.seed=3"], "--robot.sim.seed set for"),
        (
            [*FRANKA_FLAGS, "--robot.sim.simulation.episode_s=10"],
            "--robot.sim.simulation.episode_s",
        ),
        (["--teleop.ndi.serial_port=/dev/ttyUSB0"], "--teleop.ndi.serial_port set for"),
        (["--teleop.replay.path=log.jsonl"], "--teleop.replay.path set for"),
        ([*NDI_FLAGS, "--teleop.sim.seed=2"], "--teleop.sim.seed set for"),
        ([*NDI_FLAGS, "--teleop.sim.tracker.latency_s=0.03"], "--teleop.sim.tracker.latency_s"),
    ],
)
def test_a_setting_of_the_backend_not_selected_is_an_error_naming_the_flag(flags, named):
    with pytest.raises(ParsingError) as raised:  # draccus chains the config's ValueError
        parse(*flags)
    error = raised.value.__cause__
    assert isinstance(error, ValueError) and named in str(error), error
    device = named.split(".")[0]  # --robot or --teleop
    assert f"{device}.backend=" in str(error)
