"""An arm server killed mid-motion: the follower on ``backend=franka`` against franky-sim.

Two franky-sim servers (one simulated FR3 each: franky-sim serves the FR3 only, and the
follower does not care which model each arm is) stand in for the probe and the needle arm;
the cameras are still images (`franky_sim.StillFramesCamera`). The follower streams both
arms at 250 Hz (`DualArmControlLoop`) while commands at 15 Hz move the probe down and the
needle sideways at 2 cm/s; a few frames in, one server is killed (SIGKILL, as a crashed
arm server or controller). The trial alternates the killed arm by seed.

Detection is the control loop's error (the lost link, `ArmConnectionError`); from then on
every command must be refused, the other arm stopped where it was (its measured tool tip
moving < `outcome.MAX_MOTION_MM`), the robot disconnected, and one error line logged. The
killed arm cannot be measured any more: its simulation died with its server.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.control import CommandPathConfig
from lerobot_daiss.control.calibration import BaseToBaseCalibration
from lerobot_daiss.evaluation.faults.franky_sim import FrankySimServer, StillFramesCameraConfig
from lerobot_daiss.evaluation.faults.outcome import LogLines, TrialOutcome, motion_mm
from lerobot_daiss.geometry import make_transform, quaternion
from lerobot_daiss.robots.franka.arm_driver import LINK_TIMEOUT

HOSTS = {"probe": "127.0.0.52", "needle": "127.0.0.53"}
"""Loopback addresses of the two servers (apart from the test suite's 127.0.0.2/.3)."""
LOOP_LOGGER = "lerobot_daiss.robots.franka.arm_control_loop"
STOPPED_LINE = r"arm control loop stopped, stopping both arms"
RATE_HZ = 15.0
SPEED_M_S = 0.02
KILL_FRAMES = (6, 12)
"""Range of the frame the server is killed at (after the motion started)."""
MAX_DETECT_WAIT = 45
"""Frames (3 s) to wait for the loss to be noticed."""
AFTER_FRAMES = 15
"""Frames measured after detection (1 s)."""
DETECT_BOUND = math.ceil(LINK_TIMEOUT * RATE_HZ) + 1
"""Frames the loss may take to be noticed: libfranka's 1 s UDP timeout, or the drivers'
own `LINK_TIMEOUT` (1.25 s) where libfranka waits without one: 20 frames."""
FR3_T_PANDA = make_transform(
    quaternion.to_matrix(
        np.array([math.cos(math.radians(-70)), 0, 0, math.sin(math.radians(-70))])
    ),
    np.array([1.0, 0.4, 0.0]),
)
"""Where the needle arm's base stands in the probe arm's (m): a metre away, clear of the gate."""
PROBE_TOOL = [0.02, 0.0, 0.15, math.cos(math.radians(15)), 0.0, 0.0, math.sin(math.radians(15))]
"""The probe 15 cm beyond the flange, 2 cm off-axis, turned 30° about the flange z axis."""


def _follower(calibration_dir: Path, hosts: dict[str, str]):
    from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
    from lerobot_daiss.robots.daiss_follower import DaissFollower
    from lerobot_daiss.robots.franka.config_arm_driver import FrankaArmConfig
    from lerobot_daiss.robots.franka.config_franka_follower_backend import FrankaFollowerConfig

    BaseToBaseCalibration(
        fr3_T_panda=FR3_T_PANDA,
        flange_T_camera={"probe": np.eye(4), "needle": np.eye(4)},
        n_views={"probe": 12, "needle": 12},
    ).save(calibration_dir / "daiss.json")
    cameras = {"ultrasound": StillFramesCameraConfig(fps=30, width=64, height=48)}
    return DaissFollower(
        DaissFollowerConfig(
            backend="franka",
            calibration_dir=calibration_dir,
            franka=FrankaFollowerConfig(
                probe_arm=FrankaArmConfig(
                    ip=hosts["probe"], realtime=False, flange_to_tip=PROBE_TOOL
                ),
                needle_arm=FrankaArmConfig(ip=hosts["needle"], realtime=False),
                cameras=cameras,
                command_rate_hz=RATE_HZ,
                command_path=CommandPathConfig(workspace_world=((-1, -1, 0.05), (1.5, 1.5, 1.0))),
            ),
        )
    )


def kill_trial(seed: int, hosts: dict[str, str] | None = None) -> TrialOutcome:
    """Kill the probe arm's server (even seeds) or the needle arm's (odd) mid-motion."""
    from lerobot.utils.errors import DeviceNotConnectedError

    from lerobot_daiss.robots.franka.arm_driver import ArmDriverError

    hosts = hosts or HOSTS
    killed = features.ARMS[seed % 2]
    survivor = features.ARMS[1 - seed % 2]
    kill_frame = int(np.random.default_rng((seed, 5)).integers(*KILL_FRAMES))
    outcome = TrialOutcome(
        "arm_server_kill", seed, 1, DETECT_BOUND, expected_log_lines=1, note=f"{killed} killed"
    )
    with tempfile.TemporaryDirectory(prefix="daiss-fault-eval-") as tmp:
        servers = {arm: FrankySimServer(hosts[arm], Path(tmp) / f"{arm}.log") for arm in hosts}
        try:
            for server in servers.values():
                server.launch()
            for server in servers.values():
                server.wait_serving()
            follower = _follower(Path(tmp), hosts)
            with LogLines(LOOP_LOGGER, STOPPED_LINE) as lines:
                follower.connect()
                try:
                    frames = _drive(follower, servers[killed], kill_frame, survivor)
                    disconnected = not follower.is_connected  # the robot says it lost an arm
                finally:
                    follower.backend.disconnect()
            outcome.log_lines = lines.count
        finally:
            for server in servers.values():
                server.stop()
    _score(outcome, frames, kill_frame, (ArmDriverError, DeviceNotConnectedError))
    if not disconnected:
        outcome.episode_kept = False
        outcome.note += "; the follower still reports itself connected"
    return outcome


def _drive(follower, server, kill_frame: int, survivor: str) -> list[dict]:
    """Command the motion at `RATE_HZ`, kill ``server`` at ``kill_frame``; one record per
    frame: whether the loop had failed, what the command did, the survivor's tool tip."""
    observation = follower.get_observation()
    action = {n: observation[n] for n in features.action_names()}
    start = {"probe.z": action["probe.z"], "needle.x": action["needle.x"]}
    step = SPEED_M_S / RATE_HZ
    frames, detected_at = [], None
    deadline = time.monotonic()
    for k in range(kill_frame + MAX_DETECT_WAIT + AFTER_FRAMES):
        if k == kill_frame:
            server.kill()
        loop = follower.backend.loop
        failed = loop is not None and loop.error is not None
        if failed and detected_at is None:
            detected_at = k
        if detected_at is not None and k >= detected_at + AFTER_FRAMES:
            break
        action["probe.z"] = start["probe.z"] - step * k
        action["needle.x"] = start["needle.x"] + step * k
        try:
            follower.send_action(action)
            result = "queued"
        except Exception as exc:
            result = exc
        arm = follower.backend.arms[survivor]
        position = arm.read_state().tool_tip.position if arm.is_connected else None
        frames.append({"frame": k, "failed": failed, "result": result, "survivor": position})
        deadline += 1.0 / RATE_HZ
        time.sleep(max(0.0, deadline - time.monotonic()))
    return frames


def _score(outcome: TrialOutcome, frames: list[dict], kill_frame: int, refusals) -> None:
    outcome.frames = len(frames)
    failed = [f for f in frames if f["failed"]]
    if not failed:
        outcome.note += f"; the loss went unnoticed for {MAX_DETECT_WAIT} frames"
        return
    detect = failed[0]["frame"]
    outcome.detect_frames.append(detect - kill_frame)
    moving = [
        f["survivor"] for f in frames if f["frame"] < kill_frame and f["survivor"] is not None
    ]
    if len(moving) >= 2:
        speed = 1e3 * np.linalg.norm(moving[-1] - moving[-2]) * RATE_HZ
        outcome.note += f"; the other arm moving at {speed:.0f} mm/s when the server died"
    after = [f for f in frames if f["frame"] >= detect]
    outcome.commands_after_detection = sum(f["result"] == "queued" for f in after)
    unexpected = [
        f["result"]
        for f in after
        if f["result"] != "queued" and not isinstance(f["result"], refusals)
    ]
    if unexpected:
        outcome.episode_kept = False
        outcome.note += f"; unexpected {unexpected[0]!r}"
    positions = [f["survivor"] for f in after]
    if any(p is None for p in positions):
        outcome.episode_kept = False
        outcome.note += "; the surviving arm's driver disconnected"
        positions = [p for p in positions if p is not None]
    outcome.max_motion_mm = motion_mm(positions) if positions else math.inf
