"""franky-sim servers for the arm tests, one subprocess per loopback address.

franky-sim (PyPI ``franky-sim``, in the test extra) is a libfranka-protocol server with
MuJoCo inside; it serves one client at a time (a second client waits forever), so every test
gets fresh servers, stopped at teardown. The simulated arm is an FR3 starting at franky-sim's
home posture.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from arm_checks import SIM_HOST, fr3_config

from lerobot_daiss.robots.franka.franky_driver import FrankyArmDriver

FCI_PORT = 1337
SERVER_START_TIMEOUT = 60.0
"""Seconds for a franky-sim server to start serving (MuJoCo and pinocchio load first)."""
SERVING_LINE = b"Press Ctrl+C"
"""franky-sim prints this when its loop starts; its port opens earlier, when nothing answers."""


def port_listening(host: str, port: int = FCI_PORT) -> bool:
    """True if a server listens on ``host:port``, found by failing to bind it: a test
    connection would take franky-sim's only backlog slot and stall the next client."""
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError:
            return True
    return False


class FrankySimServer:
    """One ``franky-sim -s mujoco --hostname <host>`` subprocess, logging to ``log_path``."""

    def __init__(self, host: str, log_path: Path):
        self.host = host
        self.log_path = log_path
        self.process: subprocess.Popen | None = None
        self.frozen = False

    def start(self) -> None:
        if port_listening(self.host):
            raise RuntimeError(f"something already listens on {self.host}:{FCI_PORT}")
        with self.log_path.open("wb") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "franky_sim.run_server", "-s", "mujoco"]
                + ["--hostname", self.host],
                stdout=log,
                stderr=subprocess.STDOUT,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        deadline = time.monotonic() + SERVER_START_TIMEOUT
        while SERVING_LINE not in self.log_path.read_bytes() or not port_listening(self.host):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(
                    f"franky-sim on {self.host} did not start:\n{self.log_path.read_text()}"
                )
            time.sleep(0.05)

    def kill(self) -> None:
        """SIGKILL: the server dies; the kernel closes its sockets, so the client's TCP
        connection is reset at once."""
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=10)

    def freeze(self) -> None:
        """SIGSTOP: the server falls silent with its sockets open, as after a pulled cable."""
        self.process.send_signal(signal.SIGSTOP)
        self.frozen = True

    def stop(self) -> None:
        if self.process is None or self.process.poll() is not None:
            return
        if self.frozen:
            self.kill()
            return
        self.process.terminate()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.kill()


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
