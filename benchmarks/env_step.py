"""Env steps per second with all four images at the default resolution, and the split.

Runs ``lerobot_daiss/NeedleInsertion-v0`` in two conditions and times each part of a step:
physics (``mj_step`` incl. the needle–tissue model), IK (the mink QPs), camera rendering
(three cameras at 96×128), the ultrasound simulation and its feature extraction:

* ``contact`` (the headline figures): the scripted clinician drives the episode until the
  probe is pressed on the phantom and scanning, then keeps driving it while ``steps``
  env steps are timed, so the B-mode image is live (tissue, lesion, later the needle) and
  the features, planner and phase tracker do their full work. The clinician's own time is
  not counted.
* ``free``: the probe out of contact (a dark image), moving slowly in the air.

Baselines in the same run: the policy rate (``realtime_factor`` = steps/s ÷ 15 Hz; above
1 the env runs faster than the robot), the free-air step (``contact_over_free`` = contact
step time ÷ free step time) and one bare ``mujoco.mj_step`` of the same model
(``step_over_mj_step``, comparable across machines). Prints one JSON line.
Use MUJOCO_GL=egl LP_NUM_THREADS=0.

    python benchmarks/env_step.py [--steps 150] [--seed 4]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict

import gymnasium as gym
import mujoco
import numpy as np

import lerobot_daiss.envs  # noqa: F401
from lerobot_daiss import procedure_monitor
from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician, Step
from lerobot_daiss.envs import ENV_ID

MAX_LEAD_IN = 450
"""Most clinician steps (30 s at 15 Hz) allowed to reach the pressed, scanning probe."""


def timed(store: dict, key: str, fn):
    def wrapper(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            store[key] += time.perf_counter() - t0

    return wrapper


def instrument(env) -> dict[str, float]:
    """Wrap the parts of a step with timers; returns the accumulating dict (seconds)."""
    sim = env.unwrapped.sim
    parts: dict[str, float] = defaultdict(float)
    sim.scene.step = timed(parts, "physics", sim.scene.step)
    sim.controller.solve = timed(parts, "ik", sim.controller.solve)
    sim.scene.render = timed(parts, "render", sim.scene.render)
    sim.render_ultrasound = timed(parts, "ultrasound_sim", sim.render_ultrasound)
    procedure_monitor.extract_features = timed(
        parts, "ultrasound_features", procedure_monitor.extract_features
    )
    return parts


def summary(parts: dict[str, float], total: float, steps: int) -> dict:
    """Figures of ``steps`` timed steps that took ``total`` seconds."""
    per_step_ms = {k: round(1e3 * v / steps, 3) for k, v in sorted(parts.items())}
    per_step_ms["other"] = round(1e3 * total / steps - sum(per_step_ms.values()), 3)
    return {
        "steps_per_s": round(steps / total, 2),
        "step_ms": round(1e3 * total / steps, 3),
        "split_ms_per_step": per_step_ms,
    }


def run_free(env, parts: dict, steps: int, seed: int) -> tuple[float, dict]:
    """Time ``steps`` env steps with the probe moving in the air; (seconds, summary)."""
    obs, _ = env.reset(seed=seed)
    action = np.concatenate((obs["agent_pos"][:7], obs["agent_pos"][7:14]))
    for _ in range(10):  # warm-up (renderer contexts, caches)
        env.step(action)
    parts.clear()
    t0 = time.perf_counter()
    for i in range(steps):
        action[0] = 0.5 + 0.02 * np.sin(i / 15.0)
        env.step(action)
    total = time.perf_counter() - t0
    return total, summary(parts, total, steps)


def run_contact(env, parts: dict, steps: int, seed: int) -> tuple[float, dict]:
    """Time ``steps`` env steps with the clinician scanning with the probe pressed on the
    phantom; (seconds, summary with the contact and target-visible fractions)."""
    unwrapped = env.unwrapped
    env.reset(seed=seed)
    expert = ScriptedClinician(seed, unwrapped.sim.fr3_T_panda)
    expert.reset(unwrapped._last)
    for _ in range(MAX_LEAD_IN):
        env.step(expert.act(unwrapped._last))
        pressed = unwrapped._last.ultrasound.contact.in_contact
        if pressed and expert.step.value >= Step.SWEEP_START.value:
            break
    else:
        raise RuntimeError(f"seed {seed}: the probe never got pressed on the phantom")
    parts.clear()
    contact = visible = 0
    total = 0.0
    for _ in range(steps):
        action = expert.act(unwrapped._last)  # the clinician's time is not counted
        t0 = time.perf_counter()
        env.step(action)
        total += time.perf_counter() - t0
        contact += unwrapped._last.ultrasound.contact.in_contact
        visible += unwrapped._last.ultrasound.target.visible
    figures = summary(parts, total, steps)
    figures["contact_fraction"] = round(contact / steps, 3)
    figures["target_visible_fraction"] = round(visible / steps, 3)
    figures["final_clinician_step"] = expert.step.name
    return total, figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=150, help="env steps timed per condition")
    parser.add_argument("--seed", type=int, default=4, help="episode seed")
    args = parser.parse_args()
    env = gym.make(ENV_ID, disable_env_checker=True)
    policy_rate = float(env.unwrapped.sim.config.policy_rate_hz)
    parts = instrument(env)
    free_total, free = run_free(env, parts, args.steps, args.seed)
    contact_total, contact = run_contact(env, parts, args.steps, args.seed)

    sim = env.unwrapped.sim
    model, data = sim.scene.model, mujoco.MjData(sim.scene.model)
    t1 = time.perf_counter()
    for _ in range(2000):
        mujoco.mj_step(model, data)
    mj_step_s = (time.perf_counter() - t1) / 2000
    contact_step_s = contact_total / args.steps
    print(
        json.dumps(
            {
                "benchmark": "env_step",
                "steps": args.steps,
                "seed": args.seed,
                "steps_per_s": contact["steps_per_s"],
                "realtime_factor": round(1.0 / contact_step_s / policy_rate, 2),
                "contact": contact,
                "free": free,
                "contact_over_free": round(contact_total / free_total, 2),
                "policy_rate_hz": policy_rate,
                "baseline_mj_step_us": round(1e6 * mj_step_s, 3),
                "step_over_mj_step": round(contact_step_s / mj_step_s, 1),
            }
        )
    )
    env.close()


if __name__ == "__main__":
    main()
