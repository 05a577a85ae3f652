"""Fidelity of the simulation a policy learns from: probe force while pressed, joint steps.

Runs the scripted clinician through the simulation (as ``daiss-expert-eval`` does, nothing
recorded) on seeds ``start_seed … start_seed + n − 1`` and prints one JSON line:

* ``force``: the probe–gel normal force (N) as the simulation reads it for the ultrasound
  coupling (`DaissScene.probe_contact_force` at the end of each frame), over the frames of
  the clinician's scanning steps after the press (``SWEEP_START`` … ``HOLD_VIEW``: probe
  pressed by design) and over every frame from the press to the end (``pressed``):
  the fraction of frames below ``--zero-force`` (N), min / mean / max; and the fraction
  of *physics steps* of those frames with no force (a contact that breaks between frames);
* ``joint_step``: per arm, the largest per-frame change of a measured joint position
  (rad) with its seed, frame, joint (1–7), clinician step and that joint's distance to
  its nearest limit (rad), the 99.9th percentile, the largest change over three frames,
  and the bounds per joint: the IK's joint speed cap × the frame period (``bound_rad``)
  and Franka's published joint speeds × the frame period (``published_bound_rad``).

    HF_HUB_OFFLINE=1 MUJOCO_GL=egl python benchmarks/sim_fidelity.py --n-episodes 10
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from tqdm import tqdm

from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician, Step
from lerobot_daiss.sim.cartesian_controller import JOINT_SPEED_LIMITS, ik_joint_speeds
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.sim.scene import ARM_SPECS
from lerobot_daiss.sim.simulation import DaissSimulation

SCANNING = (Step.SWEEP_START, Step.SWEEP, Step.RETURN, Step.CENTRE, Step.HOLD_VIEW)
"""The clinician's steps after the press and before the needle starts: probe pressed."""


def joint_step_bound(policy_rate_hz: float, published: bool = False) -> dict[str, np.ndarray]:
    """Per arm, the largest joint step (rad) one frame allows: the IK's joint speed limits
    (or, ``published``, Franka's) in rad/s × the frame period (s)."""
    return {
        arm: (
            np.asarray(JOINT_SPEED_LIMITS[spec.robot]) if published else ik_joint_speeds(spec.robot)
        )
        / policy_rate_hz
        for arm, spec in ARM_SPECS.items()
    }


def run_episode(sim: DaissSimulation, seed: int) -> dict:
    """One expert episode: per frame the clinician step, the force (N), the physics steps'
    least force (N), and both arms' measured joints (rad)."""
    substep_forces: list[float] = []
    step_physics = sim.scene.step

    def step_and_read(n: int = 1) -> None:
        for _ in range(n):
            step_physics()
            substep_forces.append(sim.scene.probe_contact_force())

    sim.scene.step = step_and_read
    try:
        obs = sim.reset(seed)
        expert = ScriptedClinician(seed, sim.fr3_T_panda)
        expert.reset(obs)
        steps, forces, least, joints = [], [], [], {arm: [] for arm in ARM_SPECS}
        for arm in ARM_SPECS:
            joints[arm].append(sim.scene.joint_positions(arm))
        for _ in range(sim.config.episode_steps):
            action = expert.act(obs)
            if expert.done:
                break
            steps.append(expert.step)
            substep_forces.clear()
            sim.apply_action(action)
            forces.append(sim.scene.probe_contact_force())
            least.append(min(substep_forces))
            obs = sim.observe()
            for arm in ARM_SPECS:
                joints[arm].append(sim.scene.joint_positions(arm))
    finally:
        del sim.scene.step
    return {
        "seed": seed,
        "steps": steps,
        "force": np.array(forces),
        "least_force": np.array(least),
        "joints": {arm: np.array(q) for arm, q in joints.items()},
    }


def _force_summary(force: np.ndarray, least: np.ndarray, zero: float) -> dict:
    if force.size == 0:
        return {"frames": 0}
    return {
        "frames": int(force.size),
        "zero_fraction": float(np.mean(force < zero)),
        "frames_with_a_zero_physics_step": float(np.mean(least < zero)),
        "min_n": float(force.min()),
        "mean_n": float(force.mean()),
        "max_n": float(force.max()),
    }


def summarize(
    episodes: list[dict],
    zero: float,
    policy_rate_hz: float,
    limits: dict[str, tuple[np.ndarray, np.ndarray]],
) -> dict:
    """The JSON summary; ``limits`` are each arm's lower and upper joint limits (rad)."""
    scan = [np.isin(np.array(e["steps"], dtype=object), SCANNING) for e in episodes]
    pressed = []
    for mask in scan:
        after = np.zeros_like(mask)
        if mask.any():
            after[int(np.argmax(mask)) :] = True
        pressed.append(after)
    force = {}
    for name, masks in (("scanning", scan), ("pressed", pressed)):
        f = np.concatenate([e["force"][m] for e, m in zip(episodes, masks, strict=True)])
        least = np.concatenate([e["least_force"][m] for e, m in zip(episodes, masks, strict=True)])
        force[name] = _force_summary(f, least, zero)
    bound = joint_step_bound(policy_rate_hz)
    published = joint_step_bound(policy_rate_hz, published=True)
    joint_step = {}
    for arm in ARM_SPECS:
        low, high = limits[arm]
        worst, steps, three = None, [], 0.0
        for e in episodes:
            q = e["joints"][arm]
            dq = np.abs(np.diff(q, axis=0))
            steps.append(dq.max(axis=1))
            three = max(three, float(np.abs(q[3:] - q[:-3]).max(initial=0.0)))
            frame, joint = np.unravel_index(int(dq.argmax()), dq.shape)
            if worst is None or dq[frame, joint] > worst["rad"]:
                qj = q[frame + 1, joint]
                worst = {
                    "rad": float(dq[frame, joint]),
                    "seed": e["seed"],
                    "frame": int(frame),
                    "joint": int(joint) + 1,
                    "clinician_step": e["steps"][frame].name,
                    "limit_distance_rad": float(min(qj - low[joint], high[joint] - qj)),
                    "bound_rad": float(bound[arm][joint]),
                }
        joint_step[arm] = {
            "max": worst,
            "p99_9_rad": float(np.percentile(np.concatenate(steps), 99.9)),
            "max_over_3_frames_rad": three,
            "bound_rad": [round(float(b), 4) for b in bound[arm]],
            "published_bound_rad": [round(float(b), 4) for b in published[arm]],
        }
    return {
        "episodes": len(episodes),
        "seeds": [episodes[0]["seed"], episodes[-1]["seed"]],
        "zero_force_n": zero,
        "force": force,
        "joint_step": joint_step,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-episodes", type=int, default=10)
    parser.add_argument("--start-seed", type=int, default=0)
    parser.add_argument("--zero-force", type=float, default=0.05, help="N")
    args = parser.parse_args(argv)
    if args.n_episodes < 1:
        parser.error("--n-episodes must be at least 1")
    sim = DaissSimulation(SimulationConfig())
    seeds = range(args.start_seed, args.start_seed + args.n_episodes)
    episodes = [run_episode(sim, seed) for seed in tqdm(seeds, desc="episodes")]
    limits = {arm: sim.scene.joint_limits(arm) for arm in ARM_SPECS}
    print(json.dumps(summarize(episodes, args.zero_force, sim.config.policy_rate_hz, limits)))


if __name__ == "__main__":
    main()
