"""``daiss-expert-eval``: run the scripted clinician in the simulation and score it.

Prints one JSON line: ``success_rate``, ``targeting_error_mm_mean`` / ``_std`` (needle tip
to lesion centre at the end, mm, ground truth), ``phase_duration_s`` (mean seconds spent in
each phase), ``collisions`` (episodes with an arm–arm contact) and ``episodes``. Success:
tip inside the lesion at the end, target visible in the final ultrasound image, no arm
collision.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from tqdm import tqdm

from lerobot_daiss.clinician.scripted_clinician import ScriptedClinician
from lerobot_daiss.phases import Phase
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.sim.simulation import DaissSimulation


def run_episode(sim: DaissSimulation, seed: int, max_steps: int | None = None) -> dict:
    """One episode with ``seed`` (simulation and clinician), at most ``max_steps`` policy
    steps (the simulation's episode length by default); returns its scores."""
    max_steps = sim.config.episode_steps if max_steps is None else max_steps
    obs = sim.reset(seed)
    expert = ScriptedClinician(seed, sim.fr3_T_panda)
    expert.reset(obs)
    dt = 1.0 / sim.config.policy_rate_hz
    phases = [int(obs.phase)]
    for _ in range(max_steps):
        action = expert.act(obs)
        if expert.done:
            break
        sim.apply_action(action)
        obs = sim.observe()
        phases.append(int(obs.phase))
    durations = {p.name.lower(): dt * phases[1:].count(int(p)) for p in Phase}
    visible = bool(obs.ultrasound.target.visible)
    return {
        "seed": seed,
        "success": bool(sim.tip_in_target() and visible and sim.collisions == 0),
        "error_mm": 1000.0 * sim.tip_to_target(),
        "phases": phases,
        "phase_duration_s": durations,
        "collisions": int(sim.collisions),
        "target_visible": visible,
        "time_s": sim.time_s,
    }


def summarize(results: list[dict]) -> dict:
    """The JSON summary of several episodes."""
    errors = np.array([r["error_mm"] for r in results])
    return {
        "success_rate": float(np.mean([r["success"] for r in results])),
        "targeting_error_mm_mean": float(errors.mean()),
        "targeting_error_mm_std": float(errors.std()),
        "phase_duration_s": {
            p.name.lower(): float(np.mean([r["phase_duration_s"][p.name.lower()] for r in results]))
            for p in Phase
        },
        "collisions": int(sum(r["collisions"] > 0 for r in results)),
        "episodes": len(results),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-episodes", type=int, default=50)
    parser.add_argument("--start-seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.n_episodes < 1:
        parser.error("--n-episodes must be at least 1")
    sim = DaissSimulation(SimulationConfig())
    seeds = range(args.start_seed, args.start_seed + args.n_episodes)
    results = [run_episode(sim, seed) for seed in tqdm(seeds, desc="episodes")]
    print(json.dumps(summarize(results)))


if __name__ == "__main__":
    main()
