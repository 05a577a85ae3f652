"""Shared test settings: offline, headless rendering, the hypothesis profile."""

import os

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("LP_NUM_THREADS", "0")

import pytest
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

# Parallel runs (`make test`: pytest-xdist, --dist loadgroup). Each test file is one group,
# so its module fixtures (recorded datasets, trained policies) are built on one worker only.
# The files below start servers — franky-sim on 1337/1338 at the loopback addresses of
# tests/robots/franka/arm_checks.py, Rerun viewers on its default 9876 or on ports picked
# free (another worker could take such a port between the pick and the viewer's bind) —
# and share one group, so no two of them run at once.
SERVER_FILES = (
    "tests/robots/franka/",
    "tests/test_nothing_leaks.py",
    "tests/evaluation/test_fault_eval.py",
    "tests/viz/test_daiss_viz.py",
    "tests/viz/test_live_view.py",
)


def pytest_collection_modifyitems(config, items):
    for item in items:
        path = item.nodeid.split("::", 1)[0]
        group = "servers" if path.startswith(SERVER_FILES) else path
        item.add_marker(pytest.mark.xdist_group(group))
