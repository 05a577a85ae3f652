"""The follower's live view (``--robot.live_view``) on the sim backend: off, nothing of Rerun
exists; on, each observed frame and queued command arrives in its episode's recording (read
back from the file sink), with clamps and rejections as events; its server listens on
127.0.0.1 unless told otherwise."""

import json
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import psutil
import pytest
from rrd_reading import RecordingContents

from lerobot_daiss import features
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.viz import entities
from lerobot_daiss.viz.live_view import LiveView
from lerobot_daiss.viz.viewer import free_port

pytestmark = pytest.mark.timeout(300)

SEED = 3
FLAG_OFF = """
import json, sys
from pathlib import Path
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower
from lerobot_daiss import features
robot = DaissFollower(DaissFollowerConfig(calibration_dir=Path(sys.argv[1])))
robot.connect(calibrate=False)
observation = robot.get_observation()
robot.send_action({name: observation[name] for name in features.action_names()})
robot.disconnect()
print(json.dumps({"rerun_imported": "rerun" in sys.modules, "live_view": robot.live_view}))
"""


def test_off_by_default_rerun_is_not_even_imported(tmp_path):
    assert DaissFollowerConfig().live_view is False
    out = subprocess.run(
        [sys.executable, "-c", FLAG_OFF, str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=240,
        check=True,
    )
    assert json.loads(out.stdout.splitlines()[-1]) == {"rerun_imported": False, "live_view": None}


def test_a_live_view_setting_without_the_live_view_is_an_error():
    with pytest.raises(ValueError, match="add live_view=true"):
        DaissFollowerConfig(live_view_rrd_dir="rrd")


def measured_action(observation) -> dict:
    return {name: observation[name] for name in features.action_names()}


@pytest.fixture(scope="module")
def live_session(tmp_path_factory):
    """Six frames of episode 0 (one clamped and one rejected command among them), then two
    of episode 1, streamed to files; returns the directory, what the follower observed and
    sent per episode, and its frame of each command."""
    directory = tmp_path_factory.mktemp("live")
    config = DaissFollowerConfig(
        calibration_dir=directory / "calibration",
        sim=SimFollowerConfig(seed=SEED),
        live_view=True,
        live_view_rrd_dir=str(directory / "rrd"),
    )
    robot = DaissFollower(config)
    robot.connect(calibrate=False)
    session = {0: ([], []), 1: ([], [])}
    for episode, n_frames in ((0, 6), (1, 2)):
        if episode:
            robot.backend.start_episode(episode)
        for frame in range(n_frames):
            observation = robot.get_observation()
            action = measured_action(observation)
            if (episode, frame) == (0, 2):
                action["probe.z"] = 5.0  # far above the workspace box: clamped
            if (episode, frame) == (0, 4):
                action["needle.qw"] = float("nan")  # rejected: the arms hold
            sent = robot.send_action(action)
            session[episode][0].append(observation)
            session[episode][1].append(sent)
    robot.disconnect()
    assert robot.live_view is None
    return directory / "rrd", session


def test_each_episode_is_its_own_file_with_every_frame_and_command(live_session):
    directory, session = live_session
    assert sorted(p.name for p in directory.iterdir()) == ["episode_0.rrd", "episode_1.rrd"]
    for episode, (observed, sent) in session.items():
        rrd = RecordingContents(directory / f"episode_{episode}.rrd")
        n = len(observed)
        for entity in (entities.TOOL["probe"], entities.IMAGING_PLANE, entities.COMMANDS):
            np.testing.assert_array_equal(rrd.frames(entity), np.arange(n), err_msg=entity)
        _, tip = rrd.array(entities.TOOL["probe"], "Transform3D:translation")
        probe = [[o[f"probe.{axis}"] for axis in "xyz"] for o in observed]
        np.testing.assert_allclose(tip[:, 0], probe, atol=2e-6)
        _, commanded = rrd.array(entities.TIP_COMMANDED["probe"], "Scalars:scalars")
        np.testing.assert_allclose(commanded, [[s[f"probe.{a}"] for a in "xyz"] for s in sent])
        # Simulated time since the episode's start, one policy period (1/15 s) a frame.
        np.testing.assert_allclose(
            rrd.timestamps(entities.TOOL["probe"]), np.arange(n) / 15, atol=1e-6
        )
        # The episode's own phantom (drawn from its seed).
        size = PhantomSpec.sample(np.random.default_rng(SEED + episode)).size
        half = rrd.static_value(entities.PHANTOM_GEL, "Boxes3D:half_sizes")
        np.testing.assert_allclose(2 * np.asarray(half[0]), size, atol=1e-6)


def test_clamps_and_rejections_are_events(live_session):
    directory, session = live_session
    rrd = RecordingContents(directory / "episode_0.rrd")
    assert session[0][1][2]["probe.z"] == pytest.approx(0.45)  # what the clamp returned
    frames, lines = rrd.series(entities.SAFETY_EVENTS, "TextLog:text")
    assert frames.tolist() == [2, 4]
    assert lines == [
        ["workspace box clamped 1 arm command(s)"],
        ["1 action(s) rejected (NaN, inf or zero quaternion): the arms hold"],
    ]
    _, clamped = rrd.array(entities.SAFETY_COUNT["commands_clamped"], "Scalars:scalars")
    np.testing.assert_array_equal(clamped[:, 0], [0, 0, 1, 1, 1, 1])
    _, rejected = rrd.array(entities.SAFETY_COUNT["actions_rejected"], "Scalars:scalars")
    np.testing.assert_array_equal(rejected[:, 0], [0, 0, 0, 0, 1, 1])
    # The counters restart with the next episode's command pipeline.
    later = RecordingContents(directory / "episode_1.rrd")
    assert entities.SAFETY_EVENTS not in {e.lstrip("/") for e in later.entities()}
    _, rejected = later.array(entities.SAFETY_COUNT["actions_rejected"], "Scalars:scalars")
    np.testing.assert_array_equal(rejected[:, 0], [0, 0])


def listening_addresses(pid: int, ports: set[int], wait_s: float = 60.0) -> set[str]:
    """The addresses process ``pid`` listens on at ``ports``, once it listens on all."""
    deadline = time.monotonic() + wait_s
    while True:
        sockets = [
            c.laddr
            for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN and c.laddr.port in ports
        ]
        if {a.port for a in sockets} == ports or time.monotonic() > deadline:
            assert {a.port for a in sockets} == ports, f"not listening on {ports}: {sockets}"
            return {a.ip for a in sockets}
        time.sleep(0.2)


def test_the_live_server_listens_on_localhost_by_default():
    assert DaissFollowerConfig().live_view_address == "127.0.0.1"
    ports = {"live_view_grpc_port": free_port(), "live_view_web_port": free_port()}
    config = DaissFollowerConfig(live_view=True, **ports)
    view = LiveView.start(SimpleNamespace(config=config))
    try:
        assert listening_addresses(view.server.pid, set(ports.values())) == {"127.0.0.1"}
    finally:
        server = view.server
        view.close()
    assert server.poll() is not None
