"""Rerun's viewer (the binary rerun-sdk ships) as a child process bound to 127.0.0.1.

Ultrasound images are patient data: everything the view serves (the recording's gRPC
server and, with ``--serve-web``, the web viewer) listens on localhost only, unless the
caller names another address (the live view's ``--robot.live_view_address``). From another
machine, forward the ports over SSH.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
from collections.abc import Iterator
from pathlib import Path

import rerun_cli

LOCALHOST = "127.0.0.1"
ALL_INTERFACES = ("0.0.0.0", "::")


def free_port() -> int:
    """A TCP port of 127.0.0.1 nothing listens on now."""
    with socket.socket() as s:
        s.bind((LOCALHOST, 0))
        return s.getsockname()[1]


def local_address(bind: str) -> str:
    """The address this machine reaches a server listening on ``bind`` at."""
    return LOCALHOST if bind in ALL_INTERFACES else bind


def start_viewer(
    *options: str, port: int | None = None, bind: str = LOCALHOST
) -> tuple[subprocess.Popen, str]:
    """Start ``rerun <options>`` with its servers listening on ``bind`` (127.0.0.1 unless
    the caller names another address) and the gRPC one on ``port`` (None: a free one);
    returns the process and the gRPC server's URL as seen from this machine.

    wgpu renders on Vulkan unless ``WGPU_BACKEND`` says otherwise: on a machine without a
    GPU, Mesa's software driver (Debian's ``mesa-vulkan-drivers``) works.
    """
    port = free_port() if port is None else port
    binary = Path(rerun_cli.__file__).with_name("rerun")
    command = [str(binary), f"--bind={bind}", f"--port={port}", *options]
    env = {**os.environ, "WGPU_BACKEND": os.environ.get("WGPU_BACKEND", "vulkan")}
    process = subprocess.Popen(
        command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    return process, f"rerun+http://{local_address(bind)}:{port}/proxy"


def stop_viewer(process: subprocess.Popen) -> None:
    """Terminate a viewer `start_viewer` started and wait for it (killed if it has not
    stopped within 10 s)."""
    process.terminate()
    try:
        process.wait(timeout=10)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


@contextlib.contextmanager
def sigterm_deferred() -> Iterator[None]:
    """Hold a SIGTERM that arrives inside the block and re-deliver it to the handler that was
    in place once the block ends: around `start_viewer`, so the caller has the process in hand
    (to stop it) before a SIGTERM handler that exits can run. Main thread only."""
    held = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: held.append(frame))
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
        if held and callable(previous):
            previous(signal.SIGTERM, held[0])
