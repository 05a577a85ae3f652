"""DaissLeader with backend=ndi: the real sksurgerynditracker client on the fake NDI device,
driving the sim follower. Docking, motion, a MISSING tool and a silent tracker."""

import time

import numpy as np
import pytest

from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig, NDILeaderConfig
from lerobot_daiss.teleoperators.daiss_leader import DaissLeader
from lerobot_daiss.teleoperators.engagement import EngagementState
from lerobot_daiss.testing.fake_ndi import FakeNDIScript, FakeToolScript, write_dummy_rom

pytestmark = pytest.mark.timeout(90)

DOCK_FRAMES, MOVE_FRAMES, STEP_MM = 60, 60, 0.5
MISSING = [150, 200]
SILENT_AFTER = 300
PROBE_POSES = [
    [1.0, 0.0, 0.0, 0.0, 100.0 + STEP_MM * min(max(i - DOCK_FRAMES, 0), MOVE_FRAMES), 0.0, -1000.0]
    for i in range(400)
]
NEEDLE_POSES = [[1.0, 0.0, 0.0, 0.0, -50.0, 0.0, -1000.0]]


def ndi_config(serial_port: str, rom_files: list[str]) -> DaissLeaderConfig:
    return DaissLeaderConfig(
        backend="ndi", ndi=NDILeaderConfig(serial_port=serial_port, rom_files=rom_files)
    )


@pytest.fixture
def roms(tmp_path):
    return [str(write_dummy_rom(tmp_path / f"{name}.rom")) for name in ("probe", "needle")]


def test_ndi_leader_docks_follows_holds_a_missing_tool_and_survives_silence(
    start_fake, roms, tmp_path
):
    # The follower first: its simulation takes a while to start (seconds on a loaded
    # machine), and the fake device's script runs from its start, so a follower started
    # after it ate into the probe's still frames and the leader docked mid-motion.
    follower = DaissFollower(
        DaissFollowerConfig(calibration_dir=tmp_path, sim=SimFollowerConfig(seed=2))
    )
    follower.connect(calibrate=False)
    fake = start_fake(
        FakeNDIScript(
            tools=[FakeToolScript(PROBE_POSES, missing=[MISSING]), FakeToolScript(NEEDLE_POSES)],
            silent_after_frames=SILENT_AFTER,
        )
    )
    leader = DaissLeader(ndi_config(str(fake.port), roms))
    leader.connect()
    start_x = follower.get_observation()["probe.x"]
    log = []  # (frame number seen, probe state, action probe.x, needle.y, healthy)
    deadline = time.monotonic() + 9.0
    while time.monotonic() < deadline:
        follower.get_observation()
        action = leader.get_action()
        follower.send_action(action)
        reading = leader.last_reading
        log.append(
            (
                reading.tools["probe"].frame_number,
                leader.arms["probe"].state,
                action["probe.x"],
                action["needle.y"],
                reading.healthy,
            )
        )
        time.sleep(1 / 30)
    leader.disconnect()
    follower.disconnect()

    frames = np.array([r[0] for r in log])
    probe_x = np.array([r[2] for r in log])
    # Docked: until the tool has rested dock_still_s the follower holds its start pose.
    assert log[0][1] is EngagementState.DOCKING and probe_x[0] == pytest.approx(start_x)
    moved = (frames > DOCK_FRAMES + MOVE_FRAMES + 5) & (frames < MISSING[0])
    assert moved.any()
    # 60 frames × 0.5 mm along tracker x = +30 mm along the FR3's x (identity mapping).
    np.testing.assert_allclose(probe_x[moved] - start_x, 0.030, atol=1e-6)
    # MISSING: the probe arm holds, then re-engages without a jump.
    missing = np.array([r[1] is EngagementState.HOLDING for r in log])
    assert missing.any()
    assert np.ptp(probe_x[missing]) == 0.0
    # No jump anywhere: each cycle moves at most the tool's own motion since the last one.
    frame_gaps = np.maximum(np.diff(frames), 1)
    assert (np.abs(np.diff(probe_x)) <= STEP_MM * 1e-3 * frame_gaps + 1e-9).all()
    # Silence: the reader turns unhealthy, the loop keeps running and both arms hold.
    silent = np.array([not r[4] for r in log])
    assert silent.sum() > 10, "the silent device was not detected while the loop ran on"
    assert np.ptp(probe_x[silent]) == 0.0 and np.ptp([r[3] for r in log if not r[4]]) == 0.0


def test_missing_rom_file_is_named(tmp_path, roms):
    leader = DaissLeader(ndi_config("/dev/null", [roms[0], str(tmp_path / "gone.rom")]))
    with pytest.raises(FileNotFoundError, match=r"needle.*gone\.rom"):
        leader.connect()
    assert not leader.is_connected


def test_wrong_serial_port_is_named(roms):
    leader = DaissLeader(ndi_config("/dev/ttyDAISS404", roms))
    with pytest.raises(ConnectionError, match="ttyDAISS404"):
        leader.connect()
