"""franky-sim servers for the arm tests, one subprocess per loopback address.

franky-sim (PyPI ``franky-sim``, in the test extra) is a libfranka-protocol server with
MuJoCo inside; it serves one client at a time (a second client waits forever), so every test
gets fresh servers, stopped at teardown. The simulated arm is an FR3 starting at franky-sim's
home posture.
"""

from __future__ import annotations

import signal
import socket
import time
from pathlib import Path

import pytest
from arm_checks import SIM_HOST, fr3_config

from lerobot_daiss.evaluation.faults.franky_sim import FCI_PORT
from lerobot_daiss.evaluation.faults.franky_sim import FrankySimServer as FaultEvalServer
from lerobot_daiss.robots.franka.franky_driver import FrankyArmDriver


class FrankySimServer(FaultEvalServer):
    """`daiss-fault-eval`'s franky-sim child process, which the tests can also freeze."""

    def __init__(self, host: str, log_path: Path):
        super().__init__(host, log_path)
        self.frozen = False

    def freeze(self) -> None:
        """SIGSTOP: the server falls silent with its sockets open, as after a pulled cable."""
        self.process.send_signal(signal.SIGSTOP)
        self.frozen = True

    def stop(self) -> None:
        if self.frozen and self.process is not None and self.process.poll() is None:
            self.kill()  # a stopped process does not act on SIGTERM
            return
        super().stop()


@pytest.fixture
def franky_sim(tmp_path):
    """``start(host)`` launches a franky-sim server on ``host``; all stop after the test."""
    servers: list[FrankySimServer] = []

    def start(host: str = SIM_HOST) -> FrankySimServer:
        server = FrankySimServer(host, tmp_path / f"franky-sim-{host}.log")
        servers.append(server)
        server.start()
        return server

    yield start
    for server in servers:
        server.stop()


@pytest.fixture
def sim_fr3(franky_sim):
    """``connect(host, name)`` starts franky-sim on ``host`` and returns the server and a
    connected `FrankyArmDriver` (non-realtime, `PROBE_TOOL`); drivers disconnect at teardown,
    before their servers stop."""
    drivers: list[FrankyArmDriver] = []

    def connect(
        host: str = SIM_HOST, name: str = "probe_arm"
    ) -> tuple[FrankySimServer, FrankyArmDriver]:
        server = franky_sim(host)
        driver = FrankyArmDriver(fr3_config(host, realtime=False), name)
        driver.connect()
        drivers.append(driver)
        return server, driver

    yield connect
    for driver in drivers:
        driver.disconnect()


@pytest.fixture
def silent_fci():
    """A loopback FCI address that never answers: a listener on 127.0.0.10:1337 whose
    backlog is full, so the kernel drops new connection requests, as from a dead host."""
    host = "127.0.0.10"
    listener = socket.socket()
    listener.bind((host, FCI_PORT))
    listener.listen(0)
    fillers = []
    for _ in range(2):
        filler = socket.socket()
        filler.setblocking(False)
        filler.connect_ex((host, FCI_PORT))
        fillers.append(filler)
    time.sleep(0.1)
    yield host
    for sock in [*fillers, listener]:
        sock.close()
