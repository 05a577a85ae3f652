"""Hostile actions at the Robot (sim backend): whatever `send_action` is given, nothing
escapes, a bad action is rejected, counted in ``rejected_actions`` and logged (rate-limited),
the arms hold their last accepted targets, and the next valid action is executed."""

import logging
from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest
import torch

from lerobot_daiss import features
from lerobot_daiss.geometry.quaternion import as_unit_quaternion
from lerobot_daiss.robots.config_daiss_follower import DaissFollowerConfig
from lerobot_daiss.robots.config_sim_follower_backend import SimFollowerConfig
from lerobot_daiss.robots.daiss_follower import DaissFollower

pytestmark = pytest.mark.timeout(300)

NAMES = features.action_names()
LOGGER = "lerobot_daiss.robots.daiss_follower"
N_ACTIONS = 2000
"""Random action dicts thrown at the Robot; each one is one simulated period (≈ 7 ms)."""


@pytest.fixture
def follower(tmp_path):
    robot = DaissFollower(
        DaissFollowerConfig(calibration_dir=tmp_path, sim=SimFollowerConfig(seed=3))
    )
    robot.connect(calibrate=False)
    yield robot
    robot.disconnect()


def measured_action(robot) -> dict[str, float]:
    obs = robot.get_observation()
    return {n: obs[n] for n in NAMES}


def target_vector(robot) -> np.ndarray:
    probe, needle = robot.backend.targets()
    return np.concatenate((probe.as_vector(), needle.as_vector()))


def as_float(value) -> float:
    """What a genuine number means as a float (the test's own reading, not the Robot's)."""
    if isinstance(value, torch.Tensor):
        return float(value.item())
    return float(np.asarray(value, dtype=np.float64).reshape(-1)[0])


def assert_queued(robot, values: dict) -> None:
    """The targets are those of the valid action ``values``: positions clamped to each
    arm's box, quaternions normalised (either sign: the queue keeps the goal in the
    hemisphere of the pose it starts from)."""
    v = np.array([as_float(values[n]) for n in NAMES])
    pipeline = robot.backend.sim.pipeline
    probe, needle = robot.backend.targets()
    for target, box, (p, q) in (
        (probe, pipeline.probe_workspace, (0, 3)),
        (needle, pipeline.needle_workspace, (7, 10)),
    ):
        np.testing.assert_allclose(target.position, box.clamp(v[p : p + 3]).position, atol=1e-9)
        quat = as_unit_quaternion(v[q : q + 4])
        np.testing.assert_allclose(
            target.quat, np.copysign(1.0, target.quat @ quat) * quat, atol=1e-9
        )


GENUINE = (
    float,
    np.float64,
    np.float32,
    np.float16,
    np.longdouble,
    Fraction,
    np.array,
    lambda v: np.array([v]),
    lambda v: np.array([[v]], dtype=np.float32),
    torch.tensor,
    lambda v: torch.tensor([v], dtype=torch.float64),
)
"""Numbers as LeRobot and numpy/torch hand them over: each accepted for any key."""
WIDE = (
    float,
    np.float64,
    np.longdouble,
    Fraction,
    np.array,
    lambda v: torch.tensor(v, dtype=torch.float64),
)
"""The genuine types that hold a float64's range (1e300 is inf as a float32)."""

HOSTILE = (
    str,  # a numeric string, e.g. "0.512"
    lambda v: "",
    lambda v: "nan",
    lambda v: b"0.5",
    lambda v: None,
    lambda v: [v],
    lambda v: (v,),
    lambda v: {"value": v},
    lambda v: {v},
    lambda v: True,
    lambda v: False,
    lambda v: np.bool_(True),
    lambda v: np.array(True),
    lambda v: torch.tensor(True),
    lambda v: np.array([v, v]),
    lambda v: np.array([]),
    lambda v: np.full((2, 1), v),
    lambda v: np.array(v, dtype=object),
    lambda v: np.array(str(v)),
    lambda v: np.datetime64("2024-01-01"),
    lambda v: complex(v, 0.0),
    lambda v: np.complex128(v),
    lambda v: torch.tensor([v, v]),
    lambda v: float("nan"),
    lambda v: float("inf"),
    lambda v: -float("inf"),
    lambda v: np.float32("nan"),
    lambda v: np.array([np.inf]),
    lambda v: torch.tensor(float("nan")),
    lambda v: np.longdouble("1e400"),  # finite as a long double, inf as a float
    lambda v: 10**400,  # a Python int no float can hold
    Decimal,
    lambda v: object(),
)
"""Values no action key may carry."""

NOT_DICTS = (
    lambda a: None,
    lambda a: list(a.values()),
    lambda a: tuple(a.items()),
    lambda a: np.array(list(a.values())),
    lambda a: "probe.x=0.5",
)


def typed(rng, action: dict, types=GENUINE) -> dict:
    """``action`` with every value given as a random one of ``types``."""
    return {k: types[rng.integers(len(types))](v) for k, v in action.items()}


def random_valid(rng, base: dict) -> tuple[dict, bool]:
    """A valid action near ``base`` (random offsets up to 5 mm, random numeric types), or
    now and then one with a huge finite value: a position beyond any workspace (clamped)
    (x, y or up: never down into the phantom) or a quaternion scaled by 1e300 (the same
    rotation). Returns it and whether a position was pushed out of the box."""
    action = dict(base)
    for arm in features.ARMS:
        action[f"{arm}.x"] += rng.uniform(-0.005, 0.005)
    if rng.random() > 0.2:
        return typed(rng, action), False
    arm = features.ARMS[rng.integers(2)]
    if rng.random() < 0.5:
        axis, sign = ("x", "y", "z")[rng.integers(3)], rng.choice([-1.0, 1.0])
        action[f"{arm}.{axis}"] = 1e300 if axis == "z" else sign * 1e300
        return typed(rng, action, WIDE), True
    for field in ("qw", "qx", "qy", "qz"):
        action[f"{arm}.{field}"] *= 1e300
    return typed(rng, action, WIDE), False


def random_invalid(rng, base: dict):
    """An action the Robot must reject: bad values in 1–3 keys, missing or unknown keys,
    a zero or too-short quaternion, or not a dict at all."""
    action = typed(rng, base)
    kind = rng.choice(["values", "values", "values", "keys", "quaternion", "container"])
    if kind == "values":
        for key in map(str, rng.choice(NAMES, size=rng.integers(1, 4), replace=False)):
            action[key] = HOSTILE[rng.integers(len(HOSTILE))](base[key])
    elif kind == "keys":
        missing = rng.random() < 0.5
        extra = not missing or rng.random() < 0.5
        if missing:
            for key in map(str, rng.choice(NAMES, size=rng.integers(1, 4), replace=False)):
                del action[key]
        if extra:
            action[str(rng.choice(["probe.X", "needle.x ", "action.probe.x", "gripper.pos"]))] = 0.1
    elif kind == "quaternion":
        arm = features.ARMS[rng.integers(2)]
        scale = rng.choice([0.0, 1e-12])
        for field in ("qw", "qx", "qy", "qz"):
            action[f"{arm}.{field}"] = scale * base[f"{arm}.{field}"]
    else:
        return NOT_DICTS[rng.integers(len(NOT_DICTS))](base)
    return action


def test_random_actions_are_rejected_counted_and_held_and_valid_ones_run(follower, caplog):
    rng = np.random.default_rng(13)
    base = measured_action(follower)
    rejected_before = follower.rejected_actions
    clamped_before = follower.backend.sim.pipeline.clamped_commands
    invalid = pushed_out = 0
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        for i in range(N_ACTIONS):
            before = target_vector(follower)
            valid = rng.random() < 0.15
            if valid:
                action, out = random_valid(rng, base)
                pushed_out += out
            else:
                action = random_invalid(rng, base)
                invalid += 1
            try:
                sent = follower.send_action(action)
            except Exception as exc:
                pytest.fail(f"action {i} escaped with {exc!r}: {action!r}")
            after = target_vector(follower)
            assert list(sent) == NAMES
            np.testing.assert_array_equal([sent[n] for n in NAMES], after)
            if valid:
                assert_queued(follower, action)
                assert not np.array_equal(after, before), f"valid action {i} not executed"
            else:
                np.testing.assert_array_equal(after, before, err_msg=f"{i}: {action!r}")
            assert follower.rejected_actions - rejected_before == invalid, (i, action)
    assert invalid > 0.8 * N_ACTIONS
    clamped = follower.backend.sim.pipeline.clamped_commands - clamped_before
    assert pushed_out > 0 and clamped >= pushed_out  # huge positions: clamped, counted
    lines = [r.getMessage() for r in caplog.records if r.name == LOGGER]
    assert 0 < len(lines) < invalid / 10, "rejections are logged, but not one line each"
    assert all("rejected action #" in line and "the arms hold" in line for line in lines)

    # after the barrage a valid action runs as usual, and the arm gets there
    goal = dict(base, **{"probe.x": base["probe.x"] + 0.002})
    for _ in range(30):  # 2 s at the 0.25 m/s cap: back from wherever the barrage left it
        follower.send_action(goal)
    probe = follower.backend.sim.measured_tool_poses()[0].position
    np.testing.assert_allclose(
        probe, [goal[n] for n in ("probe.x", "probe.y", "probe.z")], atol=1e-3
    )


REJECTIONS = (
    ({"probe.x": "0.5"}, "'probe.x' is a str ('0.5'), not a number"),
    ({"probe.y": None}, "'probe.y' is None, not a number"),
    ({"probe.z": [0.1]}, "'probe.z' is a list"),
    ({"probe.qw": True}, "'probe.qw' is a bool"),
    ({"needle.x": np.array([0.1, 0.2])}, "'needle.x' is a numpy array of shape (2,)"),
    ({"needle.y": float("nan")}, "'needle.y' is nan"),
    ({"needle.z": 10**400}, "'needle.z' is an int too large for a float"),
    ({"probe.X": 0.1}, "unknown keys ['probe.X']"),
    ({"needle.qw": 0.0, "needle.qx": 0.0, "needle.qy": 0.0, "needle.qz": 0.0}, "needle quaternion"),
)


def test_each_rejection_is_one_line_naming_the_key_and_a_flood_is_rate_limited(follower, caplog):
    base = measured_action(follower)
    follower.send_action(base)
    held = target_vector(follower)
    for change, expected in REJECTIONS:
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger=LOGGER):
            count = follower.rejected_actions
            follower.send_action(dict(base, **change))
        assert follower.rejected_actions == count + 1
        lines = [r.getMessage() for r in caplog.records if r.name == LOGGER]
        assert len(lines) == 1 and expected in lines[0], (expected, lines)
        np.testing.assert_array_equal(target_vector(follower), held)

    caplog.clear()
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        follower.send_action({k: v for k, v in base.items() if k != "needle.qz"})
        for _ in range(250):  # the same bad action, a frame at a time: a handful of lines
            follower.send_action(dict(base, **{"probe.x": "0.5"}))
    lines = [r.getMessage() for r in caplog.records if r.name == LOGGER]
    assert "missing ['needle.qz']" in lines[0]
    assert 2 <= len(lines) <= 4, lines
    np.testing.assert_array_equal(target_vector(follower), held)


def test_numbers_as_lerobot_hands_them_are_accepted(follower):
    base = measured_action(follower)
    count = follower.rejected_actions
    replayed = {n: torch.tensor(v, dtype=torch.float32) for n, v in base.items()}  # replay
    for action in (replayed, {n: np.float32(v) for n, v in base.items()}):
        sent = follower.send_action(action)
        np.testing.assert_allclose([sent[n] for n in NAMES], [base[n] for n in NAMES], atol=1e-6)
    ints = dict(base, **{"probe.qw": 1, "probe.qx": 0, "probe.qy": np.int64(0), "probe.qz": 0})
    follower.send_action(ints)
    assert_queued(follower, ints)
    assert follower.rejected_actions == count
