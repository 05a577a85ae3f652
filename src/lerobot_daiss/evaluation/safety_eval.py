"""``daiss-safety-eval``: crossover manoeuvres and workspace excursions (paper Fig. 5).

The same full path as ``daiss-tracking-eval`` (`TeleopRig`: leader tools → simulated
tracker → the leader's docking/hold/clutch and absolute mapping → workspace clamp → target
queue → collision gate, swept over the measured arms' lag → mink IK → MuJoCo), 60 Hz, after
the tools have docked at home. Each manoeuvre drives the leader tools from home through
its waypoints along minimum-jerk paths, holds, comes back the same way and rests. Kinds
(drawn at random, seeded, from ``--kinds``):

* ``crossover``: both tools swept across each other's path to the other's side;
* ``probe_sweep`` / ``needle_sweep``: one tool sweeps through the other, which holds;
* ``excursion``: one tool is driven 3–10 cm beyond a face of its workspace box;
* ``shaft_sweep``: the needle, tilted 35–50° below horizontal towards the probe as for an
  in-plane insertion, with its tip 2–5 cm beyond the probe, is swept sideways across it
  (and back), so that its shaft crosses the probe's head or body 0–5 cm above the face:
  tool against tool, or shaft against the probe's arm cylinder, not arm against arm.

Paths are specified as follower displacements in the world (= FR3 base) frame and turned
into leader displacements in the tracker frame, with random offsets (±3 cm) and tool
tilts (up to 10°). One JSON line reports (mm, counts of 60 Hz control ticks), with the
clearances measured on the configured capsules (`SimulationConfig`'s command path), as a
surface gap ``d_ij − r_i − r_j``:

* ``collisions``: ticks ending with a physical probe-arm/needle-arm contact in MuJoCo,
  ``collision_manoeuvres`` the manoeuvres with any;
* ``min_clearance_mm``: min over all ticks of the *measured* tool poses' gap between an
  arm cylinder and any capsule of the other arm (the gate keeps c = ``clearance_mm``), and
  ``commanded_min_clearance_mm`` the same for the targets the gate executed;
* ``min_tool_gap_mm``, ``commanded_min_tool_gap_mm``: the same between the two tools'
  capsules (the gate keeps ``tool_clearance_mm``);
* ``by_kind``: per kind, its manoeuvres, collisions and the four minima;
* ``blocked_commands``: ticks in which the gate blocked at least one arm;
* ``clamped_commands``: arm commands saturated by the workspace boxes;
* ``violating_manoeuvres``: manoeuvres whose commands reaching the gate (mapped, clamped)
  violated a clearance at some tick — these would collide or approach without the gate —
  and ``violating_blocked`` how many of them the gate blocked;
* ``max_workspace_overshoot_mm``: how far any measured tool tip got outside its box
  (the clamp saturates targets; the follower's transient overshoot when it is stopped at
  a face at full speed is what shows here), and ``worst_overshoot_face`` where (arm, axis
  and side of its box, e.g. ``needle z+``); per kind too;
* ``stuck_manoeuvres``: manoeuvres after which a follower had not returned home.

``--no-gate`` runs with a gate that never blocks (`CommandPathConfig.without_gate`) while
the clearances are still measured on the configured capsules: the manoeuvres then
approach and collide, which is what the gate is for.
"""

from __future__ import annotations

import argparse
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

KINDS = ("crossover", "probe_sweep", "needle_sweep", "excursion", "shaft_sweep")
MOVE_S = (1.2, 2.0)
"""Range of the out (and return) duration (s) of one leg of a manoeuvre."""
HOLD_S = 0.4
REST_S = 0.4
LATERAL_M = 0.03
"""Random offset (± m) of a sweep's end point across the sweep direction."""
PAST_M = (0.02, 0.06)
"""How far a sweep ends beyond the other tool's home (m)."""
TILT_RAD = math.radians(10.0)
EXCURSION_M = (0.03, 0.10)
"""How far beyond a workspace face an excursion's end point lies (m)."""
SHAFT_ELEVATION_RAD = (math.radians(35.0), math.radians(50.0))
"""Shaft sweep: the needle's angle below horizontal, pointing at the probe."""
SHAFT_PAST_M = (0.02, 0.05)
"""Shaft sweep: how far beyond the probe's axis the needle tip passes (m)."""
SHAFT_CROSSING_M = (0.0, 0.05)
"""Shaft sweep: height above the probe face (m) at which the shaft crosses the probe's
axis: the head (0–24 mm) or the body above it."""
SHAFT_HALF_WIDTH_M = (0.06, 0.08)
"""Shaft sweep: the sweep runs from this far (m) on one side of the probe to as far on the
other."""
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
LEADER_PEAK_RATE = 0.6
"""Leader tool peak turn rate cap (rad/s), below the target queue's 1 rad/s."""

STILL = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0]))
"""No displacement, no rotation."""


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

    def draw(self) -> tuple[str, dict[str, list[tuple[np.ndarray, np.ndarray]]]]:
        """``(kind, {arm: waypoints})``, each waypoint ``(world displacement m, world
        rotation wxyz)`` from home, as many for both arms."""
        rng = self.rng
        kind = self.kinds[rng.integers(len(self.kinds))]
        if kind == "shaft_sweep":
            return kind, {"probe": [STILL, STILL], "needle": self._shaft_sweep()}
        moves = {arm: STILL for arm in ARMS}
        p, n = self.home["probe"], self.home["needle"]
        if kind in ("crossover", "probe_sweep"):
            moves["probe"] = (self._sweep(p, n), _random_tilt(rng))
        if kind in ("crossover", "needle_sweep"):
            moves["needle"] = (self._sweep(n, p), _random_tilt(rng))
        if kind == "excursion":
            arm = ARMS[rng.integers(2)]
            moves[arm] = (self._excursion(arm), _random_tilt(rng))
        return kind, {arm: [move] for arm, move in moves.items()}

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

    def _shaft_sweep(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The needle's two waypoints: tilted towards the probe with its tip beyond it, on
        one side of the probe, then on the other (module docstring)."""
        rng = self.rng
        probe, needle = self.home["probe"], self.home["needle"]
        heading = probe - needle
        heading[2] = 0.0
        heading /= np.linalg.norm(heading)
        across = np.array([-heading[1], heading[0], 0.0]) * rng.choice((-1.0, 1.0))
        elevation = rng.uniform(*SHAFT_ELEVATION_RAD)
        past = rng.uniform(*SHAFT_PAST_M)
        tip_height = probe[2] + rng.uniform(*SHAFT_CROSSING_M) - past * math.tan(elevation)
        # Turn the needle (home: pointing straight down) until it points at the probe,
        # `elevation` below horizontal: about the horizontal axis ⊥ the heading.
        axis = np.cross([0.0, 0.0, -1.0], heading)
        tilt = rotvec_quaternion((0.5 * math.pi - elevation) * axis / np.linalg.norm(axis))
        half_width = rng.uniform(*SHAFT_HALF_WIDTH_M)
        waypoints = []
        for side in (-1.0, 1.0):
            tip = probe + past * heading + side * half_width * across
            tip[2] = tip_height
            waypoints.append((tip - needle, tilt))
        return waypoints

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


def manoeuvre_schedule(
    home: dict[str, Pose], moves: dict, rng: np.random.Generator, dt: float
) -> tuple[list[dict[str, Pose]], list[tuple[int, int, float]]]:
    """A manoeuvre's leader waypoints (tracker frame, home first) and its tick schedule,
    one ``(from waypoint, to waypoint, progress)`` per control tick: out through the
    waypoints, hold, back the same way, rest. ``moves``: `ManoeuvrePlanner.draw`'s."""
    n = len(moves["probe"])
    world = [dict.fromkeys(ARMS, STILL)] + [{arm: moves[arm][k] for arm in ARMS} for k in range(n)]
    waypoints = [dict(home)] + [
        {arm: leader_goal(home[arm], *world[k][arm]) for arm in ARMS} for k in range(1, n + 1)
    ]
    legs = [
        (k - 1, k, _leg_ticks(rng, {arm: (world[k - 1][arm], world[k][arm]) for arm in ARMS}, dt))
        for k in range(1, n + 1)
    ]
    schedule = []
    for a, b, ticks in legs:
        schedule += [(a, b, float(minimum_jerk(i / ticks))) for i in range(ticks + 1)]
    schedule += [(n, n, 1.0)] * round(HOLD_S / dt)
    for a, b, ticks in reversed(legs):
        schedule += [(b, a, float(minimum_jerk(i / ticks))) for i in range(ticks + 1)]
    schedule += [(0, 0, 1.0)] * round(REST_S / dt)
    return waypoints, schedule


def _leg_ticks(rng: np.random.Generator, moves: dict, dt: float) -> int:
    """Control ticks of one leg of a manoeuvre: ``(arm: (start, end) waypoint)``."""
    seconds = rng.uniform(*MOVE_S)
    for (start_p, start_q), (end_p, end_q) in moves.values():
        distance = float(np.linalg.norm(end_p - start_p))
        angle = quaternion.angle_between(start_q, end_q)
        seconds = max(
            seconds, 1.875 * distance / LEADER_PEAK_SPEED, 1.875 * angle / LEADER_PEAK_RATE
        )
    return round(seconds / dt)


class _Overshoot:
    """The farthest a measured tool tip got outside its workspace box, and where."""

    def __init__(self):
        self.metres, self.face = 0.0, "none"

    def update(self, arm: str, position: np.ndarray, box) -> None:
        outside = np.concatenate((box.lower - position, position - box.upper))
        i = int(np.argmax(outside))
        if outside[i] > self.metres:
            self.metres, self.face = float(outside[i]), f"{arm} {'xyz'[i % 3]}{'-+'[i // 3]}"

    def merge(self, other: _Overshoot) -> None:
        if other.metres > self.metres:
            self.metres, self.face = other.metres, other.face

    def as_mm(self) -> dict:
        return {"max_workspace_overshoot_mm": 1e3 * self.metres, "worst_overshoot_face": self.face}


class _Minima:
    """Smallest arm-cylinder clearance and tool–tool gap (m), measured and commanded."""

    NAMES = ("min_clearance", "commanded_min_clearance", "min_tool_gap", "commanded_min_tool_gap")

    def __init__(self):
        self.values = dict.fromkeys(self.NAMES, math.inf)

    def update(self, name: str, gaps: np.ndarray) -> None:
        """``gaps``: (probe capsule, needle capsule) gaps, arm cylinders first."""
        arm = min(gaps[0].min(), gaps[:, 0].min())
        tool = gaps[1:, 1:].min() if gaps[1:, 1:].size else math.inf
        prefix = "commanded_" if name == "commanded" else ""
        for key, value in ((f"{prefix}min_clearance", arm), (f"{prefix}min_tool_gap", tool)):
            self.values[key] = min(self.values[key], float(value))

    def merge(self, other: _Minima) -> None:
        for key, value in other.values.items():
            self.values[key] = min(self.values[key], value)

    def as_mm(self) -> dict[str, float | None]:
        return {
            f"{key}_mm": None if math.isinf(value) else 1e3 * value
            for key, value in self.values.items()
        }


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
    path = nominal.command_path
    sim_config = (
        nominal
        if gate
        else SimulationConfig(
            policy_rate_hz=COMMAND_RATE_HZ,
            control_rate_hz=COMMAND_RATE_HZ,
            command_path=path.without_gate(),
        )
    )
    rig = TeleopRig(seed, tracker_config or SimulatedTrackerConfig(seed=seed), sim_config)
    pipeline, sim = rig.pipeline, rig.sim
    gate_ = pipeline.gate
    model = path.gate(sim.fr3_T_panda)  # the configured capsules (also with --no-gate)
    home = dict(LEADER_HOME)
    rig.dock(home)
    planner = ManoeuvrePlanner(rig, np.random.default_rng([seed, 5]), kinds)
    kind_counts = dict.fromkeys(KINDS, 0)
    by_kind = {
        kind: {"minima": _Minima(), "collision_manoeuvres": 0, "overshoot": _Overshoot()}
        for kind in KINDS
    }
    boxes = (pipeline.probe_workspace, pipeline.needle_workspace)
    violating = violating_blocked = blocked_manoeuvres = collision_manoeuvres = stuck = 0
    last_frame = None

    def tick(
        leader: dict[str, Pose], minima: _Minima, overshoot: _Overshoot
    ) -> tuple[bool, int, bool]:
        nonlocal last_frame
        blocked_before = gate_.blocked_count
        frame = last_frame = rig.step(leader)
        probe_cmd, needle_cmd = (
            Pose(box.clamp(frame.command[arm].position).position, frame.command[arm].quat)
            for arm, box in zip(ARMS, boxes, strict=True)
        )
        raw_violation = model.distance(probe_cmd, needle_cmd) < model.threshold
        probe, needle = frame.measured["probe"], frame.measured["needle"]
        minima.update("measured", model.gaps(probe, needle))
        minima.update("commanded", model.gaps(*gate_.held))
        for arm, pose, box in zip(ARMS, (probe, needle), boxes, strict=True):
            overshoot.update(arm, pose.position, box)
        contact = sim.scene_arm_contacts() > 0
        return raw_violation, gate_.blocked_count - blocked_before, contact

    rest_minima, rest_overshoot = _Minima(), _Overshoot()
    for _ in range(round(REST_S / rig.dt)):
        tick(home, rest_minima, rest_overshoot)
    for _ in range(n_manoeuvres):
        kind, moves = planner.draw()
        kind_counts[kind] += 1
        minima, overshoot = by_kind[kind]["minima"], by_kind[kind]["overshoot"]
        waypoints, schedule = manoeuvre_schedule(home, moves, planner.rng, rig.dt)
        any_violation = any_contact = False
        blocks = 0
        for a, b, alpha in schedule:
            leader = {arm: interpolate(waypoints[a][arm], waypoints[b][arm], alpha) for arm in ARMS}
            violation, blocked, contact = tick(leader, minima, overshoot)
            any_violation |= violation
            any_contact |= contact
            blocks += blocked
        violating += any_violation
        violating_blocked += any_violation and blocks > 0
        blocked_manoeuvres += blocks > 0
        collision_manoeuvres += any_contact
        by_kind[kind]["collision_manoeuvres"] += any_contact
        stuck += any(
            np.linalg.norm(last_frame.measured[arm].position - last_frame.command[arm].position)
            > RETURN_TOLERANCE_M
            for arm in ARMS
        )
    overall, overall_overshoot = _Minima(), _Overshoot()
    overall.merge(rest_minima)
    overall_overshoot.merge(rest_overshoot)
    for entry in by_kind.values():
        overall.merge(entry["minima"])
        overall_overshoot.merge(entry["overshoot"])
    return {
        "collisions": int(sim.collisions),
        "collision_manoeuvres": collision_manoeuvres,
        **overall.as_mm(),
        "blocked_commands": int(gate_.blocked_count),
        "clamped_commands": int(pipeline.clamped_commands),
        "manoeuvres": n_manoeuvres,
        "kinds": kind_counts,
        "by_kind": {
            kind: {
                "manoeuvres": kind_counts[kind],
                "collision_manoeuvres": entry["collision_manoeuvres"],
                **entry["minima"].as_mm(),
                **entry["overshoot"].as_mm(),
            }
            for kind, entry in by_kind.items()
            if kind_counts[kind]
        },
        "violating_manoeuvres": violating,
        "violating_blocked": violating_blocked,
        "blocked_manoeuvres": blocked_manoeuvres,
        **overall_overshoot.as_mm(),
        "stuck_manoeuvres": stuck,
        "gate": gate,
        "radius_mm": 1e3 * path.collision_radius,
        "clearance_mm": 1e3 * path.collision_clearance,
        "tool_clearance_mm": 1e3 * path.tool_clearance,
    }


def evaluate(argv: list[str] | None = None) -> dict:
    """Parse the CLI arguments, run the manoeuvres, return the summary."""
    parser = argparse.ArgumentParser(prog="daiss-safety-eval", description=__doc__.splitlines()[0])
    parser.add_argument("--n-manoeuvres", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--kinds",
        nargs="+",
        choices=KINDS,
        default=list(KINDS),
        help="manoeuvre kinds to draw from (default: all)",
    )
    parser.add_argument(
        "--no-gate", action="store_true", help="disable the collision gate (it never blocks)"
    )
    args = parser.parse_args(argv)
    if args.n_manoeuvres < 1:
        parser.error("--n-manoeuvres must be at least 1")
    return run_manoeuvres(args.n_manoeuvres, args.seed, gate=not args.no_gate, kinds=args.kinds)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: prints the summary as one JSON line."""
    print(json.dumps(evaluate(argv)))


if __name__ == "__main__":
    main()
