"""Nothing leaks (#13 item 7): every server the project starts listens on a loopback address
unless told otherwise, and no shipped config pushes to the Hugging Face Hub or uploads a run.

The servers (found with ``grep -rn "bind\\|socket\\|0.0.0.0\\|serve\\|listen" src tests``):

- Rerun's viewer, a child process started by `lerobot_daiss.viz.viewer.start_viewer` (bind
  127.0.0.1 unless the caller names another address): the follower's live view
  (``--robot.live_view=true``: web viewer and gRPC server, ``--robot.live_view_address``),
  ``daiss-viz --web`` (the same two, always 127.0.0.1), ``daiss-viz``'s native viewer and
  ``viz.screenshot`` (its gRPC server).
- The fake NDI tracker (`lerobot_daiss.testing.fake_ndi`): a pseudo-terminal, no network.
- franky-sim, the arm tests' FCI peer (tests/robots/franka/conftest.py): TCP 1337 and 1338 on
  the loopback address it is given, and, while a client is connected, its UDP link on the
  same address (franky-sim binds that one to 0.0.0.0; the project starts it through
  `lerobot_daiss.evaluation.faults.franky_sim_loopback`, which rebinds it).
- The bare TCP listeners of the Panda driver tests bind named loopback constants
  (127.0.0.4, 127.0.0.10): read, not run here.

Addresses are read from the kernel (psutil's view of the process's sockets), not from what
the code means to do. "Receiving" sockets are TCP listeners and every UDP socket (anyone who
can reach an unconnected UDP socket's address can send to it).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import ipaddress
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import psutil
import pytest
import yaml

from lerobot_daiss import features
from lerobot_daiss.viz.viewer import free_port, start_viewer, stop_viewer

pytestmark = pytest.mark.timeout(300)

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "configs"
SHIPPED_CONFIGS = sorted(CONFIG_DIR.glob("*.yaml"))

OTHER_ADDRESS = "127.0.0.2"
"""The "other" address a test names: a loopback alias on Linux, usable without a network."""

START_TIMEOUT_S = 60.0


# --- sockets as the kernel sees them ---------------------------------------------------------


def is_loopback(ip: str) -> bool:
    address = ipaddress.ip_address(ip.split("%", 1)[0])
    if address.version == 6 and address.ipv4_mapped is not None:
        address = address.ipv4_mapped
    return address.is_loopback


def receiving_sockets(pid: int, descendants: bool = True) -> list:
    """The sockets of process ``pid`` (and its descendants) that others can send to: TCP
    listeners and UDP sockets."""
    process = psutil.Process(pid)
    found = []
    for member in [process, *(process.children(recursive=True) if descendants else [])]:
        try:
            connections = member.net_connections(kind="inet")
        except psutil.NoSuchProcess:
            continue
        found += [
            c
            for c in connections
            if c.laddr
            and (
                (c.type == socket.SOCK_STREAM and c.status == psutil.CONN_LISTEN)
                or c.type == socket.SOCK_DGRAM
            )
        ]
    return found


def own_receiving_sockets() -> list:
    """`receiving_sockets` of this process alone (its child processes are checked apart)."""
    return receiving_sockets(psutil.Process().pid, descendants=False)


def listening_when_up(pid: int, ports: set[int], wait_s: float = START_TIMEOUT_S) -> list:
    """`receiving_sockets` of ``pid`` once TCP listeners on all ``ports`` are up."""
    deadline = time.monotonic() + wait_s
    while True:
        sockets = receiving_sockets(pid)
        up = {s.laddr.port for s in sockets if s.type == socket.SOCK_STREAM} >= ports
        if up:
            return sockets
        if not psutil.pid_exists(pid) or time.monotonic() > deadline:
            pytest.fail(f"process {pid} does not listen on {sorted(ports)}: {sockets}")
        time.sleep(0.1)


def addresses(sockets) -> set[str]:
    return {s.laddr.ip for s in sockets}


def off_machine(sockets) -> list:
    """The sockets reachable from another machine (bound to a non-loopback address)."""
    return [s for s in sockets if not is_loopback(s.laddr.ip)]


def two_free_ports() -> tuple[int, int]:
    while True:
        first, second = free_port(), free_port()
        if first != second:
            return first, second


# --- Rerun's viewer -------------------------------------------------------------------------


@pytest.mark.parametrize("bind", [None, OTHER_ADDRESS], ids=["default", "named"])
def test_rerun_web_viewer_and_grpc_server_listen_on_loopback_or_the_address_named(bind):
    web, grpc = two_free_ports()
    named = {} if bind is None else {"bind": bind}
    viewer, url = start_viewer("--serve-web", f"--web-viewer-port={web}", port=grpc, **named)
    try:
        sockets = listening_when_up(viewer.pid, {web, grpc})
    finally:
        stop_viewer(viewer)
    if bind is None:
        assert off_machine(sockets) == [], f"the viewer listens off this machine: {sockets}"
        assert url == f"rerun+http://127.0.0.1:{grpc}/proxy"
    else:
        assert addresses(sockets) == {bind}, sockets
        assert url == f"rerun+http://{bind}:{grpc}/proxy"


def test_the_native_viewers_grpc_server_listens_on_loopback():
    """`daiss-viz` without --web/--save and `viz.screenshot` start the native viewer; headless
    here (as the screenshot runs it), which needs a Vulkan driver (software is enough)."""
    viewer, url = start_viewer("--headless", "--hide-welcome-screen")
    grpc = int(url.rsplit(":", 1)[1].split("/", 1)[0])
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while viewer.poll() is None and time.monotonic() < deadline:
            if any(s.laddr.port == grpc for s in receiving_sockets(viewer.pid)):
                break
            time.sleep(0.1)
        if viewer.poll() is not None:
            pytest.skip(f"Rerun's headless viewer exited ({viewer.returncode}): no Vulkan here?")
        sockets = listening_when_up(viewer.pid, {grpc})
    finally:
        if viewer.poll() is None:
            stop_viewer(viewer)
    assert off_machine(sockets) == [], f"the native viewer listens off this machine: {sockets}"


def measured_action(observation) -> dict:
    return {name: observation[name] for name in features.action_names()}


def test_a_follower_with_the_live_view_serves_on_loopback_only(tmp_path):
    """The live view as ``lerobot-record``/``-teleoperate``/``-rollout`` start it: the sim
    follower with ``live_view=true`` and otherwise default addresses (free ports, so tests do
    not collide), driven by the sim leader. The viewer listens on loopback only, and the
    follower's own process opens nothing anyone can send to."""
    from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
    from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
    from lerobot_daiss.robots.daiss_follower import DaissFollower
    from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig, SimLeaderConfig
    from lerobot_daiss.teleoperators.daiss_leader import DaissLeader

    web, grpc = two_free_ports()
    config = DaissFollowerConfig(
        calibration_dir=tmp_path,
        sim=SimFollowerConfig(seed=0),
        live_view=True,
        live_view_web_port=web,
        live_view_grpc_port=grpc,
    )
    assert config.live_view_address == DaissFollowerConfig().live_view_address
    before = {(s.type, s.laddr) for s in own_receiving_sockets()}
    follower = DaissFollower(config)
    follower.connect(calibrate=False)
    try:
        leader = DaissLeader(DaissLeaderConfig(sim=SimLeaderConfig(seed=0)))
        leader.connect()
        for _ in range(5):
            follower.get_observation()
            follower.send_action(leader.get_action())
        leader.disconnect()
        server = follower.live_view.server
        viewer_sockets = listening_when_up(server.pid, {web, grpc})
        ours = [s for s in own_receiving_sockets() if (s.type, s.laddr) not in before]
    finally:
        follower.disconnect()
    assert off_machine(viewer_sockets) == [], f"live view listens off machine: {viewer_sockets}"
    assert ours == [], f"the follower's process opened sockets others can reach: {ours}"
    assert server.poll() is not None, "the viewer outlived the robot's connection"


def test_the_live_view_listens_on_the_address_named():
    from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
    from lerobot_daiss.viz.live_view import LiveView

    web, grpc = two_free_ports()
    config = DaissFollowerConfig(
        live_view=True,
        live_view_address=OTHER_ADDRESS,
        live_view_web_port=web,
        live_view_grpc_port=grpc,
    )
    view = LiveView.start(SimpleNamespace(config=config))
    try:
        sockets = listening_when_up(view.server.pid, {web, grpc})
    finally:
        view.close()
    assert addresses(sockets) == {OTHER_ADDRESS}, sockets


def daiss_viz_web_command(tmp_path: Path, web: int, grpc: int) -> list[str]:
    """``daiss-viz --web`` on a one-episode synthetic dataset, on the ports given."""
    from lerobot_daiss.testing.synthetic_dataset import DEFAULT_REPO_ID, make_synthetic_dataset

    root = make_synthetic_dataset(
        tmp_path / "ds",
        n_episodes=1,
        episode_len=8,
        image_shape=(24, 32),
        ultrasound_shape=(32, 32),
    )
    return [
        *(sys.executable, "-m", "lerobot_daiss.viz.dataset_viz"),
        *("--repo-id", DEFAULT_REPO_ID, "--root", str(root), "--episode-index", "0"),
        *("--web", "--web-port", str(web), "--grpc-port", str(grpc)),
    ]


def test_daiss_viz_web_serves_on_loopback_only(tmp_path):
    """``daiss-viz --web`` on a small dataset, as a user runs it (ports free, address its
    own): the viewer it starts listens on loopback only, and stops with it."""
    web, grpc = two_free_ports()
    command = daiss_viz_web_command(tmp_path, web, grpc)
    viz = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        sockets = listening_when_up(viz.pid, {web, grpc}, wait_s=120.0)
        viewers = psutil.Process(viz.pid).children(recursive=True)
    finally:
        viz.send_signal(signal.SIGTERM)  # daiss-viz stops its viewer on SIGTERM
        _, stderr = viz.communicate(timeout=30)
    assert sockets, stderr.decode(errors="replace")
    assert off_machine(sockets) == [], f"daiss-viz --web listens off this machine: {sockets}"
    psutil.wait_procs(viewers, timeout=10)
    assert not any(p.is_running() and p.status() != psutil.STATUS_ZOMBIE for p in viewers)


def test_daiss_viz_web_stopped_as_its_viewer_starts_leaves_no_viewer(tmp_path):
    """A SIGTERM that reaches ``daiss-viz --web`` the moment its viewer process exists (before
    the viewer listens) still stops the viewer: the handler is in place before the viewer
    starts."""
    web, grpc = two_free_ports()
    command = daiss_viz_web_command(tmp_path, web, grpc)
    viz = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + START_TIMEOUT_S
    viewers = []
    while not viewers and viz.poll() is None and time.monotonic() < deadline:
        viewers = psutil.Process(viz.pid).children(recursive=True)
    viz.send_signal(signal.SIGTERM)
    viz.wait(timeout=30)
    assert viewers, "daiss-viz --web started no viewer"
    psutil.wait_procs(viewers, timeout=15)
    assert not any(p.is_running() and p.status() != psutil.STATUS_ZOMBIE for p in viewers)


# --- the fake NDI tracker -------------------------------------------------------------------


def test_the_fake_ndi_device_and_its_client_use_no_network(tmp_path):
    """The fake tracker serves a pseudo-terminal at the path named (``--link``), and the real
    client stack (``DaissLeader`` on sksurgerynditracker) reads it: neither opens a socket."""
    pytest.importorskip("sksurgerynditracker.nditracker")
    from lerobot_daiss.teleoperators.config_daiss_leader import DaissLeaderConfig, NDILeaderConfig
    from lerobot_daiss.teleoperators.daiss_leader import DaissLeader
    from lerobot_daiss.testing.fake_ndi import default_script, start_fake_ndi, write_dummy_rom

    roms = [str(write_dummy_rom(tmp_path / f"{name}.rom")) for name in ("probe", "needle")]
    before = {(s.type, s.laddr) for s in own_receiving_sockets()}
    with start_fake_ndi(tmp_path / "somewhere" / "else", default_script()) as fake:
        assert fake.port == tmp_path / "somewhere" / "else" / "ttyNDI"
        assert fake.port.resolve().is_char_device()
        leader = DaissLeader(
            DaissLeaderConfig(
                backend="ndi", ndi=NDILeaderConfig(serial_port=str(fake.port), rom_files=roms)
            )
        )
        leader.connect()
        try:
            deadline = time.monotonic() + 10.0
            while not any(c.startswith(("BX", "TX")) for c in fake.commands()):
                assert time.monotonic() < deadline, f"the client never tracked: {fake.commands()}"
                time.sleep(0.05)
            fake_sockets = psutil.Process(fake.process.pid).net_connections(kind="inet")
            ours = [s for s in own_receiving_sockets() if (s.type, s.laddr) not in before]
        finally:
            leader.disconnect()
    assert fake_sockets == [], f"the fake NDI device opened network sockets: {fake_sockets}"
    assert ours == [], f"the NDI client opened sockets others can reach: {ours}"


# --- franky-sim, the arm tests' peer --------------------------------------------------------


@pytest.fixture(scope="module")
def arm_peers(tmp_path_factory):
    """tests/robots/franka/conftest.py as a module (its `FrankySimServer` is the peer the arm
    tests start) and tests/robots/franka/arm_checks.py (their addresses)."""
    pytest.importorskip("franky_sim")
    pytest.importorskip("franky")
    directory = ROOT / "tests" / "robots" / "franka"
    sys.path.insert(0, str(directory))
    try:
        spec = importlib.util.spec_from_file_location(
            "franka_test_peers", directory / "conftest.py"
        )
        peers = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(peers)
        import arm_checks
    finally:
        sys.path.remove(str(directory))
    return SimpleNamespace(peers=peers, checks=arm_checks)


@pytest.mark.parametrize("which", ["default", "named"])
def test_franky_sim_listens_on_the_loopback_address_it_is_given(arm_peers, tmp_path, which):
    """The arm tests' server on its default address (`arm_checks.SIM_HOST`) and on another one:
    its FCI (1337) and gripper (1338) ports listen there and nowhere else."""
    host = arm_peers.checks.SIM_HOST if which == "default" else arm_peers.checks.SECOND_SIM_HOST
    assert is_loopback(host)
    server = arm_peers.peers.FrankySimServer(host, tmp_path / "franky-sim.log")
    server.start()
    try:
        sockets = listening_when_up(server.process.pid, {1337, 1338})
    finally:
        server.stop()
    assert addresses(sockets) == {host}, sockets


def test_franky_sim_receives_only_on_loopback_while_a_client_is_connected(arm_peers, tmp_path):
    from lerobot_daiss.robots.franka.franky_driver import FrankyArmDriver

    host = arm_peers.checks.SIM_HOST
    server = arm_peers.peers.FrankySimServer(host, tmp_path / "franky-sim.log")
    server.start()
    try:
        driver = FrankyArmDriver(arm_peers.checks.fr3_config(host, realtime=False), "probe_arm")
        driver.connect()
        try:
            sockets = receiving_sockets(server.process.pid)
        finally:
            driver.disconnect()
    finally:
        server.stop()
    assert any(s.type == socket.SOCK_DGRAM for s in sockets), sockets  # the client's link is up
    assert off_machine(sockets) == [], f"franky-sim receives off this machine: {sockets}"


# --- the shipped configs --------------------------------------------------------------------


def pipeline_class(path: Path):
    """LeRobot's config class of the CLI a shipped config is for (by its name's prefix)."""
    import lerobot_daiss.plugins

    lerobot_daiss.plugins.register_all()
    from lerobot.configs.eval import EvalPipelineConfig
    from lerobot.configs.train import TrainPipelineConfig
    from lerobot.scripts.lerobot_record import RecordConfig
    from lerobot.scripts.lerobot_teleoperate import TeleoperateConfig

    kinds = {
        "record": RecordConfig,  # lerobot-record
        "teleoperate": TeleoperateConfig,  # lerobot-teleoperate
        "train": TrainPipelineConfig,  # lerobot-train
        "eval": EvalPipelineConfig,  # lerobot-eval, daiss-eval
    }
    kind = path.stem.split("_", 1)[0]
    assert kind in kinds, f"{path.name}: which CLI is it for? (add its prefix to this test)"
    return kinds[kind]


def parse_config(path: Path):
    """The config as LeRobot's CLI would run it: the file through draccus, LeRobot's defaults
    for everything the file leaves out (no command-line overrides)."""
    import draccus

    return draccus.parse(pipeline_class(path), config_path=str(path), args=[])


def leaks(config, where: str = "") -> list[str]:
    """What in a parsed config would send data off this machine or serve it to others."""
    from lerobot.configs.default import JobConfig, TrackioConfig

    found = []
    if isinstance(config, TrackioConfig) and config.enable:
        found.append(f"{where}enable: runs are tracked (trackio)")
    if isinstance(config, JobConfig) and config.is_remote:
        found.append(f"{where}target: the run goes to HF Jobs (the data is uploaded)")
    display_data = getattr(config, "display_data", False)
    display_ip = getattr(config, "display_ip", None)
    if display_data and (display_ip is None or not is_loopback(display_ip)):
        found.append(
            f"{where}display_data: LeRobot's Rerun viewer listens on all interfaces"
            " (rr.spawn passes no --bind) or streams to another host"
        )
    for field in dataclasses.fields(config):
        value = getattr(config, field.name)
        path = f"{where}{field.name}"
        if field.name in ("push_to_hub", "save_checkpoint_to_hub") and value:
            found.append(f"{path}: pushes to the Hub")
        elif field.name == "recording_repo_id" and value is not None:
            found.append(f"{path}: pushes eval recordings to the Hub")
        elif field.name == "live_view_address" and not is_loopback(value):
            found.append(f"{path}: the live view listens on {value}")
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            found += leaks(value, f"{path}.")
        elif isinstance(value, dict):
            for key, item in value.items():
                if dataclasses.is_dataclass(item):
                    found += leaks(item, f"{path}.{key}.")
    return found


def test_every_file_under_configs_is_checked():
    assert SHIPPED_CONFIGS, f"no configs under {CONFIG_DIR}"
    for path in SHIPPED_CONFIGS:
        pipeline_class(path)


@pytest.mark.parametrize("path", SHIPPED_CONFIGS, ids=lambda p: p.name)
def test_a_shipped_config_pushes_nothing_and_tracks_nothing(path):
    assert leaks(parse_config(path)) == []


def test_lerobots_own_defaults_would_push_so_the_configs_must_say_false():
    """Why the configs spell these out: LeRobot 0.7.1 pushes a recorded dataset, a trained
    policy and a Trackio run to the Hub unless told not to."""
    from lerobot.configs.dataset import DatasetRecordConfig
    from lerobot.configs.default import TrackioConfig
    from lerobot.configs.policies import PreTrainedConfig

    def default(cls, name):
        return next(f.default for f in dataclasses.fields(cls) if f.name == name)

    assert default(DatasetRecordConfig, "push_to_hub") is True
    assert default(PreTrainedConfig, "push_to_hub") is True
    assert default(TrackioConfig, "push_to_hub") is True
    assert default(TrackioConfig, "enable") is True


def test_a_hardware_recording_is_pushed_only_with_an_explicit_flag(tmp_path):
    """configs/record_hardware.yaml keeps the recording local; ``--dataset.push_to_hub=true``
    on the command line (and only that) pushes it."""
    import draccus

    path = CONFIG_DIR / "record_hardware.yaml"
    assert yaml.safe_load(path.read_text())["dataset"]["push_to_hub"] is False
    cls = pipeline_class(path)
    flagged = draccus.parse(cls, config_path=str(path), args=["--dataset.push_to_hub=true"])
    assert parse_config(path).dataset.push_to_hub is False
    assert flagged.dataset.push_to_hub is True


def unset(tree: dict, dotted: str) -> None:
    *parents, key = dotted.split(".")
    for name in parents:
        tree = tree[name]
    del tree[key]


def set_value(tree: dict, dotted: str, value) -> None:
    *parents, key = dotted.split(".")
    for name in parents:
        tree = tree.setdefault(name, {})
    tree[key] = value


MUTATIONS = {
    # prefix: [(what is changed, how)] — each must make the check above fail
    "record": [("dataset.push_to_hub", unset), ("display_data", True)],
    "teleoperate": [("display_data", True)],
    "train": [("policy.push_to_hub", unset), ("trackio", unset), ("trackio.enable", True)],
    "eval": [("eval", {"recording": True, "recording_repo_id": "someone/eval"})],
}


@pytest.mark.parametrize(
    ("path", "key", "change"),
    [
        (path, key, change)
        for path in SHIPPED_CONFIGS
        for key, change in MUTATIONS.get(path.stem.split("_", 1)[0], [])
    ],
    ids=[
        f"{path.name}-{key}"
        for path in SHIPPED_CONFIGS
        for key, _ in MUTATIONS.get(path.stem.split("_", 1)[0], [])
    ],
)
def test_the_check_catches_a_config_that_would_leak(path, key, change, tmp_path):
    """The config check can fail: a shipped config with its local-only setting removed (so
    LeRobot's default applies) or flipped is reported."""
    tree = yaml.safe_load(path.read_text())
    if change is unset:
        unset(tree, key)
    else:
        set_value(tree, key, change)
    mutated = tmp_path / path.name
    mutated.write_text(yaml.safe_dump(tree))
    assert leaks(parse_config(mutated)), f"{path.name} with {key} changed passes the check"


def test_daiss_sim_demos_defaults_keep_the_recording_local():
    """``daiss-sim-demos`` has record_sim.yaml's values as its own defaults."""
    from lerobot_daiss.recording.sim_demos import SimDemosConfig

    assert leaks(SimDemosConfig()) == []
