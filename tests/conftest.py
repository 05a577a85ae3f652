"""Shared test settings: offline, headless rendering, the hypothesis profile."""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "0")

from hypothesis import HealthCheck, settings

# Locally hypothesis explores new examples each run; in CI (CI=true) it draws the same ones
# every time, so a landing run cannot fail on a case nobody has seen.
settings.register_profile(
    "daiss",
    max_examples=200,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
    derandomize=bool(os.environ.get("CI")),
)
settings.load_profile("daiss")
