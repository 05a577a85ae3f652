"""``daiss-safety-eval``: crossover manoeuvres and workspace excursions (paper Fig. 5).

The same full path as ``daiss-tracking-eval`` (`TeleopRig`: leader tools → simulated
tracker → the leader's docking/hold/clutch and absolute mapping → workspace clamp → target
queue → collision gate → mink IK → MuJoCo), 60 Hz, after the tools have docked at home.
Each manoeuvre drives the leader tools from home along minimum-jerk paths, holds, returns
home and rests. Kinds (drawn at random, seeded):

* ``crossover``: both tools swept across each other's path to the other's side;
* ``probe_sweep`` / ``needle_sweep``: one tool sweeps through the other, which holds;
* ``excursion``: one tool is driven 3–10 cm beyond a face of its workspace box.

Paths are specified as follower displacements in the world (= FR3 base) frame and turned
into leader displacements in the tracker frame, with random offsets (±3 cm) and tool
tilts (up to 10°). One JSON line reports (mm, counts of 60 Hz control ticks):

* ``collisions``: ticks ending with a physical probe-arm/needle-arm contact in MuJoCo,
  ``collision_manoeuvres`` the manoeuvres with any;
* ``min_clearance_mm``: min over all ticks of the *measured* tool poses' centre-segment
  distance minus ``2r`` (the configured cylinders, r and c of `SimulationConfig`);
  it should stay ≥ c minus the follower's tracking error;
* ``blocked_commands``: ticks in which the gate blocked at least one arm;
* ``clamped_commands``: arm commands saturated by the workspace boxes;
* ``violating_manoeuvres``: manoeuvres whose commands reaching the gate (mapped, clamped)
  came closer than ``2r + c`` at some tick — these would collide or approach without the
  gate — and ``violating_blocked`` how many of them the gate blocked;
* ``max_workspace_overshoot_mm``: how far any measured tool tip got outside its box
  (the clamp saturates targets; the follower's transient overshoot when it is stopped at
  a face at full speed is what shows here);
* ``stuck_manoeuvres``: manoeuvres after which a follower had not returned home.

``--no-gate`` sets the gate's radius and clearance to 0 (it then never blocks) while the
clearance is still measured against the configured cylinders: the manoeuvres then
approach and collide, which is what the gate is for.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math

import numpy as np

from lerobot_daiss.evaluation.teleop_rig import (
    COMMAND_RATE_HZ,
    LEADER_HOME,
    WORLD_R_TRACKER,
    TeleopRig,
    interpolate,
    minimum_jerk,
    rotvec_quaternion,
)
from lerobot_daiss.features import ARMS
from lerobot_daiss.geometry import Pose, quaternion
from lerobot_daiss.sim.config_simulation import SimulationConfig
from lerobot_daiss.teleoperators.simulated_tracker import SimulatedTrackerConfig

KINDS = ("crossover", "probe_sweep", "needle_sweep", "excursion")
MOVE_S = (1.2, 2.0)
"""Range of the out (and return) duration (s)."""
HOLD_S = 0.4
REST_S = 0.4
LATERAL_M = 0.03
"""Random offset (± m) of a sweep's end point across the sweep direction."""
PAST_M = (0.02, 0.06)
"""How far a sweep ends beyond the other tool's home (m)."""
TILT_RAD = math.radians(10.0)
EXCURSION_M = (0.03, 0.10)
"""How far beyond a workspace face an excursion's end point lies (m)."""
RETURN_TOLERANCE_M = 0.002
"""A manoeuvre is "stuck" if, after its rest, a follower is farther than this from its
(home) command: the gate held it and did not let it return."""
EXCURSION_FACES = {
    "probe": ((2, +1), (0, -1), (1, -1), (1, +1)),
    "needle": ((2, +1), (1, +1)),
}
"""Box faces (axis, side) of each arm's own base frame an excursion may cross: the top
and the side faces within ~30 cm of the home pose that the arm can reach with the tool
pointing down (the Panda cannot fold its tool tip back to its box's near face)."""
LEADER_PEAK_SPEED = 0.2
"""Leader tool peak speed cap (m/s), below the target queue's 0.25 m/s: a longer path
takes longer, so the follower is not left behind by the queue's speed cap."""


def _random_tilt(rng: np.random.Generator) -> np.ndarray:
    axis = rng.normal(size=3)
    return rotvec_quaternion(rng.uniform(0.0, TILT_RAD) * axis / np.linalg.norm(axis))


class ManoeuvrePlanner:
    """Draws manoeuvres as world-frame follower displacements + tilts, per arm."""

    def __init__(self, rig: TeleopRig, rng: np.random.Generator, kinds=KINDS):
        self.rng = rng
        self.kinds = tuple(kinds)
        if not self.kinds or set(self.kinds) - set(KINDS):
            raise ValueError(f"kinds must be a non-empty subset of {KINDS}, got {kinds}")
        self.fr3_T_panda = rig.sim.fr3_T_panda
        probe, needle = rig.sim.measured_tool_poses()
        self.home = {"probe": probe.position, "needle": rig.sim.needle_in_fr3(needle).position}
        self.needle_home_base = needle.position
        self.workspace = {
            "probe": rig.pipeline.probe_workspace,
            "needle": rig.pipeline.needle_workspace,
        }

    def draw(self) -> tuple[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
        """``(kind, {arm: (world displacement m, world rotation wxyz)})``."""
        rng = self.rng
        kind = self.kinds[rng.integers(len(self.kinds))]
        still = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
        moves = {arm: still for arm in ARMS}
        p, n = self.home["probe"], self.home["needle"]
        if kind in ("crossover", "probe_sweep"):
            moves["probe"] = (self._sweep(p, n), _random_tilt(rng))
        if kind in ("crossover", "needle_sweep"):
            moves["needle"] = (self._sweep(n, p), _random_tilt(rng))
        if kind == "excursion":
            arm = ARMS[rng.integers(2)]
            moves[arm] = (self._excursion(arm), _random_tilt(rng))
        return kind, moves

    def _sweep(self, start: np.ndarray, through: np.ndarray) -> np.ndarray:
        """Displacement from ``start`` to beyond ``through`` (horizontal direction),
        offset randomly across the sweep and in height."""
        direction = through - start
        direction[2] = 0.0
        direction /= np.linalg.norm(direction)
        across = np.array([-direction[1], direction[0], 0.0])
        end = (
            through
            + self.rng.uniform(*PAST_M) * direction
            + self.rng.uniform(-LATERAL_M, LATERAL_M) * across
            + np.array([0.0, 0.0, self.rng.uniform(-LATERAL_M, LATERAL_M)])
        )
        return end - start

    def _excursion(self, arm: str) -> np.ndarray:
        """World displacement taking ``arm``'s tip beyond one face of its own box."""
        faces = EXCURSION_FACES[arm]
        axis, side = faces[self.rng.integers(len(faces))]
        box = self.workspace[arm]
        start = self.home[arm] if arm == "probe" else self.needle_home_base
        end = start.copy()
        face = box.upper[axis] if side > 0 else box.lower[axis]
        end[axis] = face + side * self.rng.uniform(*EXCURSION_M)
        delta = end - start  # in the arm's base frame
        return delta if arm == "probe" else self.fr3_T_panda[:3, :3] @ delta


def leader_goal(home: Pose, displacement_world, rotation_world) -> Pose:
    """The leader pose (tracker frame) that the mapping turns into the follower moving by
    ``displacement_world`` and turning by ``rotation_world`` (world frame)."""
    r = WORLD_R_TRACKER
    rotation_tracker = quaternion.from_matrix(r.T @ quaternion.to_matrix(rotation_world) @ r)
    return Pose(
        home.position + r.T @ displacement_world,
        quaternion.multiply(rotation_tracker, home.quat),
    )


def run_manoeuvres(
    n_manoeuvres: int,
    seed: int = 0,
    gate: bool = True,
    tracker_config: SimulatedTrackerConfig | None = None,
    kinds=KINDS,
) -> dict:
    """Run the manoeuvres in one simulation (kinds drawn from ``kinds``); returns the
    JSON summary."""
    nominal = SimulationConfig(policy_rate_hz=COMMAND_RATE_HZ, control_rate_hz=COMMAND_RATE_HZ)
    sim_config = (
        nominal
        if gate
        else dataclasses.replace(
            nominal,
            command_path=dataclasses.replace(
                nominal.command_path, collision_radius=0.0, collision_clearance=0.0
            ),
        )
    )
    path = nominal.command_path
    threshold = 2.0 * path.collision_radius + path.collision_clearance
    rig = TeleopRig(seed, tracker_config or SimulatedTrackerConfig(seed=seed), sim_config)
    pipeline, sim = rig.pipeline, rig.sim
    gate_ = pipeline.gate
    home = dict(LEADER_HOME)
    rig.dock(home)
    planner = ManoeuvrePlanner(rig, np.random.default_rng([seed, 5]), kinds)
    kind_counts = dict.fromkeys(KINDS, 0)
    min_distance = math.inf
    max_overshoot = 0.0
    boxes = (pipeline.probe_workspace, pipeline.needle_workspace)
    violating = violating_blocked = blocked_manoeuvres = collision_manoeuvres = stuck = 0
    last_frame = None

    def tick(leader: dict[str, Pose]) -> tuple[bool, int, bool]:
        nonlocal min_distance, max_overshoot, last_frame
        blocked_before = gate_.blocked_count
        frame = last_frame = rig.step(leader)
        probe_cmd, needle_cmd = (
            Pose(box.clamp(frame.command[arm].position).position, frame.command[arm].quat)
            for arm, box in zip(ARMS, boxes, strict=True)
        )
        raw_violation = gate_.distance(probe_cmd, needle_cmd) < threshold
        probe, needle = frame.measured["probe"], frame.measured["needle"]
        min_distance = min(min_distance, gate_.distance(probe, needle))
        for pose, box in zip((probe, needle), boxes, strict=True):
            outside = np.maximum(box.lower - pose.position, pose.position - box.upper)
            max_overshoot = max(max_overshoot, float(outside.max()))
        contact = sim.scene_arm_contacts() > 0
        return raw_violation, gate_.blocked_count - blocked_before, contact

    for _ in range(round(REST_S / rig.dt)):
        tick(home)
    for _ in range(n_manoeuvres):
        kind, moves = planner.draw()
        kind_counts[kind] += 1
        goals = {arm: leader_goal(home[arm], *moves[arm]) for arm in ARMS}
        distance = max(float(np.linalg.norm(moves[arm][0])) for arm in ARMS)
        move_s = max(planner.rng.uniform(*MOVE_S), 1.875 * distance / LEADER_PEAK_SPEED)
        n_move, n_hold, n_rest = (round(s / rig.dt) for s in (move_s, HOLD_S, REST_S))
        path = [minimum_jerk(k / n_move) for k in range(n_move + 1)]
        alphas = path + [1.0] * n_hold + path[::-1] + [0.0] * n_rest
        any_violation = any_contact = False
        blocks = 0
        for alpha in alphas:
            leader = {arm: interpolate(home[arm], goals[arm], float(alpha)) for arm in ARMS}
            violation, blocked, contact = tick(leader)
            any_violation |= violation
            any_contact |= contact
            blocks += blocked
        violating += any_violation
        violating_blocked += any_violation and blocks > 0
        blocked_manoeuvres += blocks > 0
        collision_manoeuvres += any_contact
        stuck += any(
            np.linalg.norm(last_frame.measured[arm].position - last_frame.command[arm].position)
            > RETURN_TOLERANCE_M
            for arm in ARMS
        )
    return {
        "collisions": int(sim.collisions),
        "collision_manoeuvres": collision_manoeuvres,
        "min_clearance_mm": 1e3 * (min_distance - 2.0 * nominal.command_path.collision_radius),
        "blocked_commands": int(gate_.blocked_count),
        "clamped_commands": int(pipeline.clamped_commands),
        "manoeuvres": n_manoeuvres,
        "kinds": kind_counts,
        "violating_manoeuvres": violating,
        "violating_blocked": violating_blocked,
        "blocked_manoeuvres": blocked_manoeuvres,
        "max_workspace_overshoot_mm": 1e3 * max_overshoot,
        "stuck_manoeuvres": stuck,
        "gate": gate,
        "radius_mm": 1e3 * nominal.command_path.collision_radius,
        "clearance_mm": 1e3 * nominal.command_path.collision_clearance,
    }


def evaluate(argv: list[str] | None = None) -> dict:
    """Parse the CLI arguments, run the manoeuvres, return the summary."""
    parser = argparse.ArgumentParser(prog="daiss-safety-eval", description=__doc__.splitlines()[0])
    parser.add_argument("--n-manoeuvres", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--no-gate", action="store_true", help="disable the collision gate (r = c = 0)"
    )
    args = parser.parse_args(argv)
    if args.n_manoeuvres < 1:
        parser.error("--n-manoeuvres must be at least 1")
    return run_manoeuvres(args.n_manoeuvres, args.seed, gate=not args.no_gate)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: prints the summary as one JSON line."""
    print(json.dumps(evaluate(argv)))


if __name__ == "__main__":
    main()
