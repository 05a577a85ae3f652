"""A clean first run: LeRobot's video decoding set up without noise at start.

`make test` / `make demo` install Debian's ffmpeg where they can (Makefile `system-deps`),
so torchcodec loads FFmpeg and LeRobot picks it silently; without FFmpeg, LeRobot falls
back to PyAV and says so once.
"""

import subprocess
import sys


def _ffmpeg_libraries_present() -> bool:
    out = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True).stdout
    return "libavcodec.so." in out


def test_lerobot_dataset_config_picks_its_decoder_without_a_traceback():
    code = (
        "from lerobot.configs.default import DatasetConfig\n"
        "print(DatasetConfig(repo_id='daiss/sim_demos').video_backend)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    if _ffmpeg_libraries_present():
        assert proc.stdout.strip() == "torchcodec"
        assert "pyav" not in proc.stderr.lower()
    else:
        assert proc.stdout.strip() == "pyav"
        assert proc.stderr.count("Falling back to 'pyav'") == 1
