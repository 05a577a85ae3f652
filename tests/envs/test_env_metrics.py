"""``info["metrics"]`` of the gym env against the simulation's own ground truth."""

import gymnasium as gym
import numpy as np
import pytest

import lerobot_daiss.envs  # noqa: F401  (registers the gym id)
from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician
from lerobot_daiss.control import CommandPathConfig
from lerobot_daiss.envs import ENV_ID
from lerobot_daiss.envs.needle_insertion_env import NOT_REACHED, FailureReason, phase_metric
from lerobot_daiss.geometry import Pose
from lerobot_daiss.phases import Phase
from lerobot_daiss.sim.config_simulation import SimulationConfig

METRIC_NAMES = {
    "targeting_error_mm",
    "phase_reached",
    *(phase_metric(p) for p in Phase),
    "phase2_time_s",
    "probe_overshoot_mm",
    "target_in_view_fraction",
    "commands_blocked",
    "commands_clamped",
    "actions_rejected",
    "collisions",
    "success",
    "failure_code",
}
EXPERT_SEED = 4
"""A seed the scripted clinician completes (tests/clinician)."""
DT = 1 / 15


def make_env(episode_s: float, **simulation):
    config = SimulationConfig(episode_s=episode_s, **simulation)
    return gym.make(ENV_ID, simulation=config, disable_env_checker=True)


def hold_action(obs):
    return np.asarray(obs["agent_pos"][:14])


@pytest.fixture(scope="module")
def expert_episode():
    """A whole scripted-clinician episode: per step the info and the sim's ground truth."""
    env = make_env(45.0)
    sim = env.unwrapped.sim
    _, info = env.reset(seed=EXPERT_SEED)
    expert = ScriptedClinician(EXPERT_SEED, sim.fr3_T_panda)
    expert.reset(env.unwrapped.last_observation)
    steps = []
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(expert.act(env.unwrapped.last_observation))
        done = terminated or truncated
        last = env.unwrapped.last_observation
        steps.append(
            {
                "info": info,
                "error_mm": 1e3 * sim.tip_to_target(),
                "time_s": sim.time_s,
                "target_visible": bool(last.ultrasound.target.visible),
                "probe_mm": 1e3 * sim.scene.tool_pose("probe", "phantom")[0].copy(),
                "blocked": sim.pipeline.gate.blocked_count,
                "clamped": sim.pipeline.clamped_commands,
                "collisions": sim.collisions,
                "terminated": terminated,
            }
        )
    env.close()
    return steps


@pytest.mark.slow
def test_every_step_reports_flat_float_metrics(expert_episode):
    for step in expert_episode:
        metrics = step["info"]["metrics"]
        assert set(metrics) == METRIC_NAMES
        assert all(type(v) is float and np.isfinite(v) for v in metrics.values())


@pytest.mark.slow
def test_expert_metrics_match_the_ground_truth(expert_episode):
    phases = np.array([s["info"]["phase"] for s in expert_episode])
    successes = np.array([s["info"]["is_success"] for s in expert_episode])
    for k, step in enumerate(expert_episode):
        m = step["info"]["metrics"]
        assert m["targeting_error_mm"] == pytest.approx(step["error_mm"], abs=1e-9)
        assert m["phase_reached"] == phases[: k + 1].max()
        assert sum(m[phase_metric(p)] for p in Phase) == pytest.approx(step["time_s"])
        for p in Phase:
            assert m[phase_metric(p)] == pytest.approx(DT * np.sum(phases[: k + 1] == p))
        assert m["success"] == float(successes[: k + 1].any())  # sticky, as LeRobot's `any`
        assert m["commands_blocked"] == step["blocked"]
        assert m["commands_clamped"] == step["clamped"]
        assert m["collisions"] == step["collisions"]
        assert m["actions_rejected"] == 0.0
    end = expert_episode[-1]
    m = end["info"]["metrics"]
    assert end["terminated"] and end["info"]["is_success"]
    assert m["success"] == 1.0 and FailureReason(int(m["failure_code"])) is FailureReason.SUCCESS
    assert m["phase_reached"] == Phase.NEEDLE_INSERTION
    inserting = phases == Phase.NEEDLE_INSERTION
    visible = np.array([s["target_visible"] for s in expert_episode])
    assert m["target_in_view_fraction"] == pytest.approx(visible[inserting].mean())
    # The older end-of-episode keys carry the same values.
    assert end["info"]["targeting_error_mm"] == m["targeting_error_mm"]
    assert end["info"]["phase_duration_s"] == {p.name: m[phase_metric(p)] for p in Phase}
    assert end["info"]["target_in_view_fraction"] == m["target_in_view_fraction"]


@pytest.mark.slow
def test_phase2_time_runs_from_first_contact_to_the_target_plane(expert_episode):
    phases = np.array([s["info"]["phase"] for s in expert_episode])
    entered_scanning = np.argmax(phases >= Phase.ANATOMICAL_SCANNING)
    entered_alignment = np.argmax(phases >= Phase.NEEDLE_ALIGNMENT)
    assert 0 < entered_scanning < entered_alignment
    for k, step in enumerate(expert_episode):
        m = step["info"]["metrics"]
        if k < entered_alignment:
            assert m["phase2_time_s"] == NOT_REACHED
        else:
            assert m["phase2_time_s"] == pytest.approx(DT * (entered_alignment - entered_scanning))
            assert m["phase2_time_s"] == pytest.approx(m[phase_metric(Phase.ANATOMICAL_SCANNING)])


@pytest.mark.slow
def test_probe_overshoot_is_the_probes_furthest_travel_from_the_target_plane(expert_episode):
    """-1 until the target plane is acquired, then the running maximum of the probe tip's
    distance from where it was at that step (ground truth, phantom frame). The clinician
    holds its view from then on, so its overshoot stays small (< 2 mm: the probe settles
    while the needle moves; a scan running past the plane would be tens of mm)."""
    phases = np.array([s["info"]["phase"] for s in expert_episode])
    acquired = np.argmax(phases >= Phase.NEEDLE_ALIGNMENT)
    probe = np.array([s["probe_mm"] for s in expert_episode])
    travel = np.maximum.accumulate(np.linalg.norm(probe[acquired:] - probe[acquired], axis=1))
    overshoot = np.array([s["info"]["metrics"]["probe_overshoot_mm"] for s in expert_episode])
    assert (overshoot[:acquired] == NOT_REACHED).all()
    np.testing.assert_allclose(overshoot[acquired:], travel, atol=1e-9)
    assert overshoot[-1] < 2.0


def test_holding_still_times_out_in_phase_0():
    env = make_env(10 / 15)
    obs, info = env.reset(seed=2)
    assert info["metrics"]["failure_code"] == FailureReason.TIMEOUT
    for _ in range(10):
        obs, _, terminated, truncated, info = env.step(hold_action(obs))
    env.close()
    m = info["metrics"]
    assert truncated and not terminated
    assert m["phase_reached"] == 0 and m["phase2_time_s"] == NOT_REACHED and m["success"] == 0
    reason = FailureReason(int(m["failure_code"]))
    assert reason is FailureReason.TIMEOUT
    assert reason.describe(int(m["phase_reached"])) == "timeout in phase 0 (PROBE_POSITIONING)"


def test_a_clinician_stopped_while_scanning_times_out_in_phase_1():
    env = make_env(60 / 15)
    env.reset(seed=EXPERT_SEED)
    expert = ScriptedClinician(EXPERT_SEED, env.unwrapped.sim.fr3_T_panda)
    expert.reset(env.unwrapped.last_observation)
    truncated = False
    while not truncated:
        *_, truncated, info = env.step(expert.act(env.unwrapped.last_observation))
    env.close()
    m = info["metrics"]
    assert m["phase_reached"] == Phase.ANATOMICAL_SCANNING
    assert m["phase2_time_s"] == NOT_REACHED
    assert m[phase_metric(Phase.ANATOMICAL_SCANNING)] > 0
    reason = FailureReason(int(m["failure_code"]))
    assert reason.describe(int(m["phase_reached"])) == "timeout in phase 1 (ANATOMICAL_SCANNING)"


def test_counters_count_clamped_rejected_and_blocked_commands():
    env = make_env(20 / 15)
    sim = env.unwrapped.sim
    obs, _ = env.reset(seed=1)
    far = hold_action(obs)
    far[2] = 5.0  # probe 5 m up: clamped to the workspace box
    for k in range(1, 4):
        obs, _, _, _, info = env.step(far)
        assert info["metrics"]["commands_clamped"] == k == sim.pipeline.clamped_commands
    bad = hold_action(obs)
    bad[0] = np.nan
    for k in range(1, 3):
        obs, _, _, _, info = env.step(bad)
        assert info["action_rejected"] and info["metrics"]["actions_rejected"] == k
    assert info["metrics"]["commands_blocked"] == 0
    # A new episode starts from zero; the probe commanded onto the needle is held by the gate.
    obs, info = env.reset(seed=1)
    assert info["metrics"]["commands_clamped"] == info["metrics"]["actions_rejected"] == 0
    needle = sim.needle_in_fr3(Pose.from_vector(obs["agent_pos"][7:14]))
    onto_needle = np.concatenate([needle.position, obs["agent_pos"][3:14]])
    for _ in range(10):
        obs, _, _, _, info = env.step(onto_needle)
    env.close()
    m = info["metrics"]
    assert m["commands_blocked"] > 0 and m["commands_blocked"] == sim.pipeline.gate.blocked_count
    assert m["collisions"] == 0 and m["actions_rejected"] == 0


def test_arms_in_contact_fail_with_a_collision():
    """Without the gate the probe driven onto the needle touches it."""
    no_gate = CommandPathConfig().without_gate()
    env = make_env(45 / 15, command_path=no_gate)
    obs, _ = env.reset(seed=1)
    needle = env.unwrapped.sim.needle_in_fr3(Pose.from_vector(obs["agent_pos"][7:14]))
    onto_needle = np.concatenate([needle.position, obs["agent_pos"][3:14]])
    truncated = False
    while not truncated:
        obs, _, _, truncated, info = env.step(onto_needle)
    m = info["metrics"]
    assert m["collisions"] == env.unwrapped.sim.collisions > 0
    assert FailureReason(int(m["failure_code"])) is FailureReason.COLLISION
    assert info["arm_collisions"] == m["collisions"]
    env.close()


@pytest.mark.parametrize(
    ("succeeded", "collided", "phase_reached", "tip_in_lesion", "expected", "text"),
    [
        (True, True, 3, False, FailureReason.SUCCESS, "success"),
        (False, True, 3, True, FailureReason.COLLISION, "arm collision"),
        (False, False, 2, True, FailureReason.TIMEOUT, "timeout in phase 2 (NEEDLE_ALIGNMENT)"),
        (False, False, 3, False, FailureReason.TIP_OUTSIDE_LESION, "inserted, tip outside"),
        (False, False, 3, True, FailureReason.LESION_NOT_VISIBLE, "lesion not visible"),
    ],
)
def test_failure_reason_rule(succeeded, collided, phase_reached, tip_in_lesion, expected, text):
    reason = FailureReason.classify(
        succeeded=succeeded,
        collided=collided,
        phase_reached=phase_reached,
        tip_in_lesion=tip_in_lesion,
    )
    assert reason is expected
    assert text in reason.describe(phase_reached)
