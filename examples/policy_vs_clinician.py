"""Where a policy's needle commands leave the clinician's: one closed-loop episode per seed.

    python examples/policy_vs_clinician.py --policy.path=CKPT --seeds=1000:1004

The policy drives the simulated procedure (`NeedleInsertionEnv`) while the scripted
clinician watches and labels each frame with its own command, as `daiss-dagger` does with
``--beta=0``. Per frame it keeps the measured needle tip, the policy's needle target and
the clinician's, all relative to the planned entry point and in the probe's axes (lateral
x, elevation y, depth z along the beam; mm), so an elevation error is one column. Prints
one JSON line per seed: the tracker phase reached, and per phase the median |policy −
clinician| needle target per axis and the tip's offset from the entry on the phase's last
frame; ``--frames`` also prints every tenth frame.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from lerobot_daiss import features
from lerobot_daiss.geometry.quaternion import to_matrix
from lerobot_daiss.phases import Phase

PROBE_QUAT = features.state_indices(features.pose_names("probe")[3:])
NEEDLE_POS = features.state_indices(features.pose_names("needle")[:3])  # also in the action
(PHASE,) = features.state_indices([features.PHASE_NAME])
ENTRY = features.state_indices(features.PLAN_NAMES[:3])


def in_entry_frame(state: np.ndarray, needle_point: np.ndarray, fr3_T_panda) -> np.ndarray:
    """A needle-arm point (Panda base, m) from the planned entry, in the probe's axes (mm)."""
    point = fr3_T_panda[:3, :3] @ needle_point + fr3_T_panda[:3, 3]
    return 1e3 * to_matrix(state[PROBE_QUAT]).T @ (point - state[ENTRY])


def run(policy, env, seed: int, show_frames: bool) -> dict:
    from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician

    obs, _ = env.reset(seed=seed)
    sim = env.unwrapped
    fr3_T_panda = sim.sim.fr3_T_panda
    clinician = ScriptedClinician(seed, fr3_T_panda)
    clinician.reset(sim.last_observation)
    policy.reset()
    rows: dict[int, list] = {}
    done, frame = False, 0
    while not done:
        label = clinician.act(sim.last_observation)
        action = policy.act(obs)
        state = np.asarray(obs["agent_pos"], float)
        tip, commanded, labelled = (
            in_entry_frame(state, v[NEEDLE_POS], fr3_T_panda) for v in (state, action, label)
        )
        rows.setdefault(int(state[PHASE]), []).append((tip, commanded, labelled))
        if show_frames and frame % 10 == 0:
            print(
                frame,
                Phase(int(state[PHASE])).name,
                clinician.step.name,
                *(v.round(1) for v in (tip, commanded, labelled)),
            )
        obs, _, terminated, truncated, _ = env.step(action)
        done, frame = terminated or truncated, frame + 1
    per_phase = {}
    for phase, values in sorted(rows.items()):
        tip, commanded, labelled = (np.array(v) for v in zip(*values, strict=True))
        per_phase[Phase(phase).name] = {
            "frames": len(values),
            "policy_minus_clinician_median_abs_mm": np.median(abs(commanded - labelled), 0)
            .round(2)
            .tolist(),
            "last_tip_from_entry_mm": tip[-1].round(2).tolist(),
        }
    return {"seed": seed, "phase_reached": Phase(max(rows)).name, "per_phase": per_phase}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy.path", dest="policy_path", required=True)
    parser.add_argument("--seeds", default="1000:1004", help="START:STOP")
    parser.add_argument("--frames", action="store_true", help="also print every tenth frame")
    args = parser.parse_args()

    import gymnasium as gym

    from lerobot_daiss.envs import ENV_ID
    from lerobot_daiss.policies.closed_loop import ClosedLoopPolicy

    policy = ClosedLoopPolicy.load(args.policy_path)
    env = gym.make(ENV_ID, disable_env_checker=True)
    start, _, stop = args.seeds.partition(":")
    for seed in range(int(start), int(stop)):
        print(json.dumps(run(policy, env, seed, args.frames)), flush=True)
    env.close()


if __name__ == "__main__":
    main()
