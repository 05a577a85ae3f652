"""A franky-sim server (libfranka's protocol, MuJoCo inside) as a child process, and a
still-image LeRobot camera, for the arm-server trials of ``daiss-fault-eval``.

franky-sim (PyPI ``franky-sim``, in the ``test`` extra) serves one simulated FR3 on
``<host>:1337``; each server needs a loopback address of its own. It serves one client at a
time, so each trial starts fresh servers and stops them after.
"""

from __future__ import annotations

import importlib.util
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from lerobot.cameras.camera import Camera
from lerobot.cameras.configs import CameraConfig

FCI_PORT = 1337
START_TIMEOUT_S = 60.0
"""Seconds for a server to start serving (MuJoCo and its robot model load first)."""
SERVING_LINE = b"Press Ctrl+C"
"""What franky-sim prints once its loop runs (its port opens earlier, unanswered)."""


def franky_sim_missing() -> str | None:
    """Why the arm-server trials cannot run here (franky or franky-sim not importable), or
    None."""
    for module, extra in (("franky_sim", "franky-sim"), ("franky", "franky-control")):
        if importlib.util.find_spec(module) is None:
            return f"{extra} is not installed (pip install -e '.[test]')"
    return None


def port_listening(host: str) -> bool:
    """A server listens on ``host:1337`` (found by failing to bind it: a test connection
    would take franky-sim's only backlog slot)."""
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, FCI_PORT))
        except OSError:
            return True
    return False


class FrankySimServer:
    """One franky-sim server (``run_server -s mujoco --hostname <host>``) as a child
    process, started through `franky_sim_loopback` so that it receives on ``host`` only."""

    def __init__(self, host: str, log_path: Path):
        self.host = host
        self.log_path = log_path
        self.process: subprocess.Popen | None = None

    def launch(self) -> None:
        """Start the process (`wait_serving` waits for it)."""
        if port_listening(self.host):
            raise RuntimeError(f"something already listens on {self.host}:{FCI_PORT}")
        with self.log_path.open("wb") as log:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "lerobot_daiss.evaluation.faults.franky_sim_loopback"]
                + ["-s", "mujoco"]
                + ["--hostname", self.host],
                stdout=log,
                stderr=subprocess.STDOUT,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )

    def start(self) -> None:
        """`launch`, then `wait_serving`."""
        self.launch()
        self.wait_serving()

    def wait_serving(self) -> None:
        deadline = time.monotonic() + START_TIMEOUT_S
        while SERVING_LINE not in self.log_path.read_bytes() or not port_listening(self.host):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(
                    f"franky-sim on {self.host} did not start:\n{self.log_path.read_text()}"
                )
            time.sleep(0.05)

    def kill(self) -> None:
        """SIGKILL, as a crashed arm server: the kernel resets its connections at once."""
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.process is None or self.process.poll() is not None:
            return
        self.process.terminate()
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.kill()


@CameraConfig.register_subclass("daiss_still_frames")
@dataclass
class StillFramesCameraConfig(CameraConfig):
    """A camera showing one grey level (``grey``: 0 is a dark, uncoupled ultrasound image)."""

    grey: int = 0


class StillFramesCamera(Camera):
    """`StillFramesCameraConfig`'s camera: no device, the same frame on every read."""

    def __init__(self, config: StillFramesCameraConfig):
        super().__init__(config)
        self.config = config
        self._connected = False

    @property
    def is_connected(self) -> bool:
        return self._connected

    @staticmethod
    def find_cameras() -> list[dict]:
        return []

    def connect(self, warmup: bool = True) -> None:
        self._connected = True

    def read(self) -> np.ndarray:
        return np.full((self.height, self.width, 3), self.config.grey, np.uint8)

    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        return self.read()

    def disconnect(self) -> None:
        self._connected = False
