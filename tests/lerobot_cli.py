"""Running LeRobot's real CLIs from the tests: offline, from this venv, log on failure."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent
"""The venv's scripts: ``lerobot-train``, ``lerobot-eval``, ``lerobot-rollout``, …"""


def run_cli(cmd: list[str], timeout: float) -> str:
    """Run ``cmd`` offline; returns stdout + stderr, or fails the test with the log's tail."""
    env = {**os.environ, "HF_HUB_OFFLINE": "1"}
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-4000:]
    return log
