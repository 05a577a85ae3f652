"""Rollouts in LeRobot's evaluation loop, written as one .rrd per episode and read back: the
frames of each episode, the predicted chunk against the actions then executed, the safety
counters and the failure reason against daiss-eval's report."""

import json

import numpy as np
import pytest
from rrd_reading import RecordingContents

from lerobot_daiss import features
from lerobot_daiss.envs.needle_insertion_env import phase_metric
from lerobot_daiss.evaluation.policy_eval import failure_reason, report_from_eval_info
from lerobot_daiss.phases import Phase
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.sim.phantom import PhantomSpec
from lerobot_daiss.viz import entities
from lerobot_daiss.viz.rollout_recorder import NO_CHUNK_NOTE, record_rollouts

pytestmark = pytest.mark.timeout(600)

SIM = SimulationConfig(
    episode_s=1.0, camera_height=48, camera_width=64, ultrasound_height=64, ultrasound_width=64
)
"""One-second episodes (15 steps) with the tiny policy's image sizes."""
CHUNK_SIZE, N_ACTION_STEPS = 6, 3
N_EPISODES, BATCH = 3, 2
"""Two batches of two envs: the fourth episode LeRobot runs is not evaluated."""
START_SEED = 1000


def evaluate(policy, preprocessor, postprocessor, rrd_dir, n_episodes, batch):
    """LeRobot's `eval_policy_all` (what ``eval_main`` runs) inside `record_rollouts`; returns
    daiss-eval's report of its eval_info."""
    from lerobot.envs import close_envs, make_env, make_env_pre_post_processors
    from lerobot.scripts import lerobot_eval

    from lerobot_daiss.envs.configuration_daiss import DaissEnvConfig

    env_config = DaissEnvConfig(sim=SIM)
    envs = make_env(env_config, n_envs=batch, use_async_envs=False)
    env_pre, env_post = make_env_pre_post_processors(env_config, policy.config)
    rollout = lerobot_eval.rollout
    try:
        with record_rollouts(rrd_dir, n_episodes, failure_reason):
            info = lerobot_eval.eval_policy_all(
                envs,
                policy,
                env_pre,
                env_post,
                preprocessor,
                postprocessor,
                n_episodes,
                start_seed=START_SEED,
            )
    finally:
        close_envs(envs)
    assert lerobot_eval.rollout is rollout  # LeRobot's loop is its own again
    assert "predict_action_chunk" not in vars(policy)
    path = rrd_dir.parent / "eval_info.json"
    path.write_text(json.dumps(info))
    return report_from_eval_info(path)


@pytest.fixture(scope="module")
def phase_act_rollouts(tmp_path_factory):
    """An untrained PhaseACT (relative actions) evaluated on 3 episodes in batches of 2."""
    from lerobot_daiss.testing.tiny_policy import untrained_phase_act

    base = tmp_path_factory.mktemp("rollouts")
    policy, preprocessor, postprocessor = untrained_phase_act(base, CHUNK_SIZE, N_ACTION_STEPS)
    rrd_dir = base / "eval" / "rrd"
    report = evaluate(policy, preprocessor, postprocessor, rrd_dir, N_EPISODES, BATCH)
    return rrd_dir, report


def steps_of(episode: dict) -> int:
    """The episode's policy steps, from the env's time in each phase (they sum to it)."""
    seconds = sum(episode[phase_metric(p)] for p in Phase)
    return round(seconds * SIM.policy_rate_hz)


def test_one_file_per_evaluated_episode(phase_act_rollouts):
    rrd_dir, report = phase_act_rollouts
    assert sorted(p.name for p in rrd_dir.iterdir()) == [
        f"episode_{i}.rrd" for i in range(N_EPISODES)
    ]
    assert [e["episode_ix"] for e in report["episodes"]] == list(range(N_EPISODES))


@pytest.mark.parametrize("episode_ix", range(N_EPISODES))
def test_every_step_is_a_frame_with_the_scene_chunk_events_and_outcome(
    phase_act_rollouts, episode_ix
):
    rrd_dir, report = phase_act_rollouts
    episode = report["episodes"][episode_ix]
    rrd = RecordingContents(rrd_dir / f"episode_{episode_ix}.rrd")
    steps = steps_of(episode)
    assert steps == SIM.episode_steps  # an untrained policy times out
    per_step = [
        *entities.TOOL.values(),
        entities.IMAGING_PLANE,
        entities.COLLISION_CYLINDERS,
        entities.COMMANDS,
        entities.PHASE_ID,
        *entities.CAMERA.values(),
        *entities.SAFETY_COUNT.values(),
    ]
    for entity in per_step:
        np.testing.assert_array_equal(rrd.frames(entity), np.arange(steps), err_msg=entity)
    np.testing.assert_allclose(rrd.timestamps(entities.COMMANDS), np.arange(steps) / 15, atol=1e-6)

    # This episode's phantom (drawn from its seed), not the nominal one.
    size = PhantomSpec.sample(np.random.default_rng(episode["seed"])).size
    half = rrd.static_value(entities.PHANTOM_GEL, "Boxes3D:half_sizes")
    np.testing.assert_allclose(2 * np.asarray(half[0]), size, atol=1e-6)

    for name in entities.SAFETY_COUNTERS:
        _, counts = rrd.array(entities.SAFETY_COUNT[name], "Scalars:scalars")
        assert counts[-1, 0] == episode[name]

    frames, text = rrd.series(entities.OUTCOME, "TextLog:text")
    assert frames.tolist() == [steps - 1]
    assert text == [[episode["failure_reason"]]]
    assert entities.NOTES not in {e.lstrip("/") for e in rrd.entities()}


@pytest.mark.parametrize("episode_ix", range(N_EPISODES))
def test_the_chunk_is_drawn_where_the_next_actions_go(phase_act_rollouts, episode_ix):
    rrd_dir, _ = phase_act_rollouts
    rrd = RecordingContents(rrd_dir / f"episode_{episode_ix}.rrd")
    steps = SIM.episode_steps
    _, commands = rrd.array(entities.COMMANDS, "Points3D:positions")  # FR3 base
    commanded = dict(zip(features.ARMS, commands.transpose(1, 0, 2), strict=True))
    for arm in features.ARMS:
        frames, chunks = rrd.array(entities.CHUNK[arm], "Points3D:positions")
        # A new chunk whenever the queue of n_action_steps actions has run dry.
        np.testing.assert_array_equal(frames, np.arange(0, steps, N_ACTION_STEPS))
        assert chunks.shape == (len(frames), CHUNK_SIZE, 3)
        _, strips = rrd.array(entities.CHUNK[arm], "LineStrips3D:strips")
        np.testing.assert_array_equal(strips[:, 0], chunks)
        # Its first n_action_steps points are the actions executed from that frame on (the
        # needle's converted from the Panda base to the FR3 base), chunk point 0 this frame's.
        for frame, chunk in zip(frames, chunks, strict=True):
            executed = commanded[arm][frame : frame + N_ACTION_STEPS]
            np.testing.assert_allclose(chunk[: len(executed)], executed, atol=2e-6)


def test_a_policy_without_chunks_is_drawn_with_its_actions_and_a_note(tmp_path):
    """A policy that never calls ``predict_action_chunk``: the executed actions and a note."""
    import torch
    from lerobot.policies import PreTrainedPolicy
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.processor import (
        PolicyProcessorPipeline,
        policy_action_to_transition,
        transition_to_policy_action,
    )

    state_index = [features.state_names().index(n) for n in features.action_names()]

    class HoldPolicy(PreTrainedPolicy):
        """Commands the measured tool tips."""

        config_class = ACTConfig
        name = "hold"

        def __init__(self):
            super().__init__(ACTConfig(device="cpu"))

        def reset(self):
            pass

        def select_action(self, batch, **kwargs):
            return batch["observation.state"][:, state_index]

        def get_optim_params(self):
            return []

        def forward(self, batch):
            raise NotImplementedError

        def predict_action_chunk(self, batch, **kwargs):
            raise NotImplementedError

    identity = PolicyProcessorPipeline(steps=[])
    action_identity = PolicyProcessorPipeline(
        steps=[], to_transition=policy_action_to_transition, to_output=transition_to_policy_action
    )
    rrd_dir = tmp_path / "rrd"
    with torch.no_grad():
        report = evaluate(HoldPolicy(), identity, action_identity, rrd_dir, 1, 1)
    rrd = RecordingContents(rrd_dir / "episode_0.rrd")
    assert not {f"/{entities.CHUNK[arm]}" for arm in features.ARMS} & rrd.entities()
    frames, notes = rrd.series(entities.NOTES, "TextLog:text")
    assert frames.tolist() == [0] and notes == [[NO_CHUNK_NOTE]]
    np.testing.assert_array_equal(rrd.frames(entities.COMMANDS), np.arange(SIM.episode_steps))
    _, outcome = rrd.series(entities.OUTCOME, "TextLog:text")
    assert outcome == [[report["episodes"][0]["failure_reason"]]]
