import gymnasium as gym
import numpy as np
import pytest

import lerobot_daiss.envs  # noqa: F401  (registers the gym id)
from lerobot_daiss import features
from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician
from lerobot_daiss.envs import ENV_ID
from lerobot_daiss.phases import Phase
from lerobot_daiss.sim.config_simulation import SimulationConfig


@pytest.fixture(scope="module")
def env():
    env = gym.make(ENV_ID, simulation=SimulationConfig(episode_s=20 / 15), disable_env_checker=True)
    yield env
    env.close()


def hold_action(obs):
    return np.concatenate((obs["agent_pos"][:7], obs["agent_pos"][7:14]))


def test_spaces_and_observation_contract(env):
    obs, info = env.reset(seed=1)
    assert set(obs["pixels"]) == set(features.IMAGE_KEYS)
    assert obs["pixels"]["ultrasound"].shape == (128, 128, 3)
    assert obs["pixels"]["overhead"].shape == (96, 128, 3)
    assert obs["agent_pos"].shape == (len(features.state_names()),)
    assert env.observation_space.contains(obs)
    assert env.action_space.shape == (14,)
    assert info["phase"] == Phase.PROBE_POSITIONING and info["is_success"] is False
    # No contact at the start: the ultrasound image is dark.
    assert obs["pixels"]["ultrasound"].max() == 0
    phase_index = features.state_names().index("phase")
    assert obs["agent_pos"][phase_index] == 0.0


def test_same_seed_identical_episode_different_seed_differs(env):
    def rollout(seed):
        obs, _ = env.reset(seed=seed)
        frames = [obs["agent_pos"]]
        action = hold_action(obs)
        action[2] -= 0.05  # lower the probe 5 cm
        for _ in range(5):
            obs, *_ = env.step(action)
            frames.append(obs["agent_pos"])
        return np.array(frames), obs["pixels"]["overhead"]

    a, img_a = rollout(5)
    b, img_b = rollout(5)
    c, _ = rollout(6)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(img_a, img_b)
    assert not np.array_equal(a, c)


def test_end_of_episode_info_carries_the_scores(env):
    obs, _ = env.reset(seed=2)
    for _ in range(20):
        obs, reward, terminated, truncated, info = env.step(hold_action(obs))
    assert truncated and not terminated
    assert reward == 0.0 and not info["is_success"]
    assert info["targeting_error_mm"] > 10.0  # the needle never left its ready pose
    assert set(info["phase_duration_s"]) == {p.name for p in Phase}
    assert sum(info["phase_duration_s"].values()) == pytest.approx(20 / 15)
    assert info["collisions_blocked"] == 0 and info["arm_collisions"] == 0
    assert info["target_in_view_fraction"] == 0.0


def test_nan_action_holds_the_arms(env):
    obs, _ = env.reset(seed=3)
    start = obs["agent_pos"][:14].copy()
    bad = hold_action(obs)
    bad[2] = np.nan
    for _ in range(5):
        obs, _, _, _, info = env.step(bad)
        assert info["action_rejected"]
    np.testing.assert_allclose(obs["agent_pos"][:3], start[:3], atol=5e-4)
    zero_quat = hold_action(obs)
    zero_quat[10:14] = 0.0
    obs, _, _, _, info = env.step(zero_quat)
    assert info["action_rejected"]


def test_bad_inputs_raise(env):
    env.reset(seed=4)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(13))
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=2**40)
    with pytest.raises(ValueError, match="unknown camera"):
        env.unwrapped.sim.scene.render("thermal", 96, 128)


def _press_with_the_clinician(blank: bool, n_steps: int = 70) -> dict:
    """The scripted clinician lowers the probe onto the phantom (contact by step ~45)."""
    env = gym.make(
        ENV_ID,
        simulation=SimulationConfig(episode_s=n_steps / 15),
        blank_ultrasound=blank,
        disable_env_checker=True,
    )
    sim = env.unwrapped.sim
    obs, _ = env.reset(seed=4)
    prior = env.unwrapped.last_observation.plan.target.copy()
    expert = ScriptedClinician(4, sim.fr3_T_panda)
    expert.reset(env.unwrapped.last_observation)
    seen = {"max_pixel": 0, "phases": [], "targets": [], "max_force_n": 0.0, "contact": False}
    for _ in range(n_steps):
        obs, *_ = env.step(expert.act(env.unwrapped.last_observation))
        last = env.unwrapped.last_observation
        seen["max_pixel"] = max(seen["max_pixel"], int(obs["pixels"]["ultrasound"].max()))
        seen["phases"].append(int(obs["agent_pos"][features.state_names().index("phase")]))
        seen["targets"].append(last.plan.target.copy())
        seen["max_force_n"] = max(seen["max_force_n"], sim.scene.probe_contact_force())
        seen["contact"] |= bool(last.ultrasound.contact.in_contact)
    env.close()
    seen["prior"] = prior
    return seen


def test_blank_ultrasound_blinds_the_policy_the_tracker_and_the_planner():
    real = _press_with_the_clinician(blank=False)
    assert real["max_pixel"] > 0 and real["contact"]
    assert max(real["phases"]) >= Phase.ANATOMICAL_SCANNING
    blank = _press_with_the_clinician(blank=True)
    # The probe did press on the phantom, as hard as with the real image …
    assert blank["max_force_n"] >= SimulationConfig().contact_force_n
    # … but nothing downstream of the image saw it.
    assert blank["max_pixel"] == 0 and not blank["contact"]
    assert set(blank["phases"]) == {Phase.PROBE_POSITIONING}
    np.testing.assert_array_equal(np.array(blank["targets"]), np.tile(blank["prior"], (70, 1)))


def test_lerobot_env_config_maps_features_to_dataset_names():
    from lerobot.envs.utils import env_to_policy_features

    from lerobot_daiss.envs.configuration_daiss import DaissEnvConfig

    cfg = DaissEnvConfig()
    policy_features = env_to_policy_features(cfg)
    assert policy_features["observation.state"].shape == (len(features.state_names()),)
    assert policy_features["observation.images.ultrasound"].shape == (3, 128, 128)
    assert policy_features["observation.images.overhead"].shape == (3, 96, 128)
    assert cfg.gym_id == ENV_ID
    with pytest.raises(ValueError, match="policy rate"):
        DaissEnvConfig(fps=30)


def test_env_config_takes_image_sizes_and_episode_length_from_the_simulation_config():
    from lerobot.envs.utils import env_to_policy_features

    from lerobot_daiss.envs.configuration_daiss import DaissEnvConfig

    cfg = DaissEnvConfig(sim=SimulationConfig(camera_height=48, camera_width=64, episode_s=2.0))
    assert env_to_policy_features(cfg)["observation.images.overhead"].shape == (3, 48, 64)
    assert env_to_policy_features(cfg)["observation.images.ultrasound"].shape == (3, 128, 128)
    assert cfg.episode_length == 30 and cfg.gym_kwargs["max_episode_steps"] == 30
    env = gym.make(cfg.gym_id, disable_env_checker=True, **cfg.gym_kwargs)
    obs, _ = env.reset(seed=0)
    assert obs["pixels"]["overhead"].shape == (48, 64, 3)
    for _ in range(29):
        *_, truncated, _ = env.step(np.asarray(obs["agent_pos"][:14]))
        assert not truncated
    *_, truncated, _ = env.step(np.asarray(obs["agent_pos"][:14]))
    assert truncated
    env.close()
