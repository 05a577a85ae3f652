"""Hostile actions at the gym env: an action of the wrong shape raises ValueError before
anything runs; one of the right shape that is not 14 real numbers with valid quaternions is
rejected, counted in ``actions_rejected``, and the arms hold their last accepted targets;
the next valid action runs as usual."""

import logging

import numpy as np
import pytest
import torch

from lerobot_daiss.envs.needle_insertion_env import NeedleInsertionEnv
from lerobot_daiss.geometry.quaternion import as_unit_quaternion

pytestmark = pytest.mark.timeout(300)

N_ACTIONS = 2000
"""Random actions thrown at the env; each accepted or rejected one is one simulated period."""
LOGGER = "lerobot_daiss.envs.needle_insertion_env"


@pytest.fixture
def env():
    env = NeedleInsertionEnv()
    yield env
    env.close()


def targets(env) -> np.ndarray:
    pipeline = env.sim.pipeline
    return np.concatenate(
        (pipeline.probe_queue.goal.as_vector(), pipeline.needle_queue.goal.as_vector())
    )


def assert_queued(env, action) -> None:
    """The targets are those of the valid ``action``: positions clamped to each arm's box,
    quaternions normalised (up to sign: the queue keeps the goal's hemisphere)."""
    v = np.array([float(x) for x in action])
    pipeline = env.sim.pipeline
    got = targets(env)
    for box, p in ((pipeline.probe_workspace, 0), (pipeline.needle_workspace, 7)):
        np.testing.assert_allclose(got[p : p + 3], box.clamp(v[p : p + 3]).position, atol=1e-9)
        quat = as_unit_quaternion(v[p + 3 : p + 7])
        np.testing.assert_allclose(
            got[p + 3 : p + 7], np.copysign(1.0, got[p + 3 : p + 7] @ quat) * quat, atol=1e-9
        )


VALID_FORMS = (
    lambda a: a.astype(np.float32),
    lambda a: a.astype(np.float64),
    lambda a: a.astype(np.longdouble),
    lambda a: a.tolist(),
    lambda a: tuple(a.tolist()),
    lambda a: [np.float32(x) for x in a],
    lambda a: [np.array(x) for x in a],
    lambda a: torch.tensor(a, dtype=torch.float32),
)
"""14 real numbers as a policy or a script may pass them."""


def _set(a, i, value):
    a = list(a)
    a[i] = value
    return a


BAD_CONTENT = (
    lambda a, i, rng: _set(a, i, np.nan),
    lambda a, i, rng: np.where(np.arange(14) == i, rng.choice([np.inf, -np.inf]), a),
    lambda a, i, rng: np.where(np.arange(14) == i, np.nan, a).astype(np.float32),
    lambda a, i, rng: a.astype(str),  # numeric strings
    lambda a, i, rng: a.astype(bytes),
    lambda a, i, rng: a.astype(object),
    lambda a, i, rng: a > 0,  # bools
    lambda a, i, rng: a.astype(np.complex128),
    lambda a, i, rng: np.zeros(14, dtype="datetime64[s]"),
    lambda a, i, rng: _set(a, i, True),  # numpy would make it 1.0
    lambda a, i, rng: _set(a, i, "0.5"),
    lambda a, i, rng: _set(a, i, None),
    lambda a, i, rng: _set(a, i, 10**400),
    lambda a, i, rng: _set(a, i, complex(1.0, 0.0)),
    lambda a, i, rng: np.where(np.arange(14) == i, np.longdouble("1e400"), a.astype(np.longdouble)),
    lambda a, i, rng: np.where((np.arange(14) >= 3) & (np.arange(14) < 7), 0.0, a),
    lambda a, i, rng: np.where((np.arange(14) >= 10), 1e-12 * a, a),
)
"""Right shape, wrong content: rejected and counted."""

BAD_SHAPE = (
    lambda a: a[:13],
    lambda a: np.append(a, 0.0),
    lambda a: np.array([]),
    lambda a: a[None],
    lambda a: a[:, None],
    lambda a: a[0],
    lambda a: None,
    lambda a: "probe",
    lambda a: {"probe.x": a[0]},
    lambda a: [*a[:13].tolist(), [0.0, 1.0]],  # ragged
    lambda a: [[x] for x in a],
)
"""Not 14 values: ValueError, nothing runs."""


def random_valid(rng, base: np.ndarray) -> tuple[object, bool]:
    """A valid action near ``base`` (offsets up to 5 mm), in a random form; now and then a
    position beyond any workspace (clamped; never down into the phantom) or a quaternion
    scaled by 1e300. Returns it and whether a position was pushed out of the box."""
    a = base.copy()
    a[[0, 7]] += rng.uniform(-0.005, 0.005, 2)
    form = VALID_FORMS[rng.integers(len(VALID_FORMS))]
    if rng.random() > 0.2:
        return form(a), False
    start = 7 * rng.integers(2)
    if rng.random() < 0.5:
        axis = rng.integers(3)
        a[start + axis] = 1e300 if axis == 2 else rng.choice([-1e300, 1e300])
        return a, True
    a[start + 3 : start + 7] *= 1e300
    return a, False


def test_random_actions_are_rejected_counted_and_held_and_shape_errors_raise(
    env, monkeypatch, caplog
):
    obs, _ = env.reset(seed=3)
    base = obs["agent_pos"][:14].astype(float)
    frozen = env.last_observation
    # Rendering and reading the images is 2/3 of a step and plays no part in what an action
    # does, so the barrage re-uses the first frame; the last step below renders again.
    monkeypatch.setattr(env.sim, "observe", lambda: frozen)
    rng = np.random.default_rng(13)
    rejected = pushed_out = periods = 0
    clamped_before = env.sim.pipeline.clamped_commands
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        for i in range(N_ACTIONS):
            before, time_s = targets(env), env.sim.time_s
            draw = rng.random()
            if draw < 0.15:
                action = BAD_SHAPE[rng.integers(len(BAD_SHAPE))](base)
                with pytest.raises(ValueError, match="shape"):
                    env.step(action)
                assert env.sim.time_s == time_s, f"{i}: a shape error ran the simulation"
                np.testing.assert_array_equal(targets(env), before)
                continue
            valid = draw < 0.3
            if valid:
                action, out = random_valid(rng, base)
                pushed_out += out
            else:
                bad = BAD_CONTENT[rng.integers(len(BAD_CONTENT))]
                action = bad(base, rng.integers(14), rng)
                rejected += 1
            try:
                *_, info = env.step(action)
            except Exception as exc:
                pytest.fail(f"action {i} escaped with {exc!r}: {action!r}")
            periods += 1
            assert info["action_rejected"] is not valid, (i, action)
            assert info["metrics"]["actions_rejected"] == rejected, (i, action)
            if valid:
                assert_queued(env, action)
                assert not np.array_equal(targets(env), before), f"valid action {i} not executed"
            else:
                np.testing.assert_array_equal(targets(env), before, err_msg=f"{i}: {action!r}")
    assert env.sim.time_s == pytest.approx(periods / env.sim.config.policy_rate_hz)
    assert rejected > 0.6 * N_ACTIONS
    assert pushed_out > 0 and env.sim.pipeline.clamped_commands - clamped_before >= pushed_out
    lines = [r.getMessage() for r in caplog.records if r.name == LOGGER]
    assert 0 < len(lines) < rejected / 10, "rejections are logged, but not one line each"

    monkeypatch.undo()
    goal = base.copy()
    goal[0] += 0.002
    for _ in range(30):  # 2 s at the 0.25 m/s cap: back from wherever the barrage left it
        obs, _, _, _, info = env.step(goal)
    assert not info["action_rejected"]
    np.testing.assert_allclose(obs["agent_pos"][:3], goal[:3], atol=1e-3)


def test_a_rejection_is_logged_naming_the_value(env, caplog):
    obs, _ = env.reset(seed=4)
    action = obs["agent_pos"][:14].tolist()
    action[5] = "0.5"
    with caplog.at_level(logging.WARNING, logger=LOGGER):
        *_, info = env.step(action)
    assert info["action_rejected"] and info["metrics"]["actions_rejected"] == 1
    [line] = [r.getMessage() for r in caplog.records if r.name == LOGGER]
    assert "'probe.qy' is a str ('0.5'), not a number" in line
