"""One full control tick for both arms: command submit (validate + workspace clamp + queue
push), queue step (LERP + SLERP + face braking) and collision gate, as at 1 kHz with a new
command every tick (the worst case; teleoperation sends one every ~17 ms).

Cases: the arms apart (``tick``: the gate passes the first pair it tries), every command
colliding (``blocked_tick``: all three of the gate's candidate pairs evaluated), the arms
apart with measured poses given to the gate (``swept_tick``: the gate sweeps its capsules
over the lag), and the arms apart with a stand-in gate that costs nothing
(``pipeline_only``: the command path's own share; ``tick`` minus it is the gate's).

Prints one JSON line: p50/p99 (µs) of each case and, as the reference, one plain
`scipy.spatial.transform.Slerp` evaluation timed after every tick (interleaved, so that a
varying machine load weighs on both alike); ``tick_p50_over_scipy_slerp`` is the ratio
(target ≤ 0.3), ``pipeline_only_p50_over_scipy_slerp`` the same without the gate.

``--load`` runs CPU-burning child processes (one per core by default) during the
measurement, so the same command reports p99 under load; ``load`` says which (``none
added`` / ``N CPU-burning processes added``), with the 1-minute load average before and
after (other work on the machine loads it too).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
import time

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from lerobot_daiss.control import (
    CollisionGate,
    DualArmCommandPipeline,
    TargetQueue,
    WorkspaceLimits,
)
from lerobot_daiss.geometry import Pose, make_transform, quaternion

N_TICKS = 20_000
CONTROL_PERIOD = 1e-3
COMMAND_PERIOD = 1.0 / 60.0
DOWN = np.array([0.0, 1.0, 0.0, 0.0])
BURN = "while True:\n    pass\n"


def _percentiles_us(samples_ns: np.ndarray) -> tuple[float, float]:
    p50, p99 = np.percentile(samples_ns, [50, 99]) / 1e3
    return float(p50), float(p99)


def make_pipeline(gate=None) -> DualArmCommandPipeline:
    probe_start = Pose(np.array([0.5, -0.1, 0.3]), DOWN)
    needle_start = Pose(np.array([0.5, -0.15, 0.3]), DOWN)
    tool_axis = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.2]])
    panda_base = make_transform(quaternion.to_matrix([0.0, 0.0, 0.0, 1.0]), [1.0, 0.0, 0.0])
    if gate is None:
        gate = CollisionGate(
            tool_axis, tool_axis, radius=0.03, clearance=0.01, fr3_T_panda=panda_base
        )
    return DualArmCommandPipeline(
        TargetQueue(probe_start, CONTROL_PERIOD, COMMAND_PERIOD),
        TargetQueue(needle_start, CONTROL_PERIOD, COMMAND_PERIOD),
        WorkspaceLimits([0.2, -0.4, 0.05], [0.8, 0.4, 0.6]),
        WorkspaceLimits([0.2, -0.4, 0.05], [0.8, 0.4, 0.6]),
        gate,
    )


class _Gated:
    __slots__ = ("d_min", "needle", "needle_blocked", "probe", "probe_blocked")


class PassingGate:
    """A stand-in gate that executes every pair at no cost (keeping it, as the real one)."""

    def __init__(self):
        self.result = _Gated()
        self.result.d_min, self.result.probe_blocked, self.result.needle_blocked = 1.0, False, False

    def reset(self, probe: Pose, needle: Pose) -> float:
        return 1.0

    def filter(self, probe, needle, probe_measured=None, needle_measured=None):
        self.result.probe, self.result.needle = probe, needle
        return self.result


def commands(rng: np.random.Generator, needle_offset_y: float) -> list[tuple[Pose, Pose]]:
    """Command pairs jittering ±1 cm (1σ) about two centres ``needle_offset_y`` apart (FR3
    frame): 0.25 m keeps them apart, 0.0 makes every command collide. Built before timing."""
    probe = np.array([0.5, -0.1, 0.3]) + 0.01 * rng.standard_normal((N_TICKS, 3))
    # The Panda base faces the FR3 (180° about z), so its y axis points the other way.
    needle_centre = np.array([0.5, 0.1 - needle_offset_y, 0.3])
    needle = needle_centre + 0.01 * rng.standard_normal((N_TICKS, 3))
    quats = quaternion.as_unit_quaternion(DOWN + 0.05 * rng.standard_normal((N_TICKS, 2, 4)))
    return [(Pose(probe[i], quats[i, 0]), Pose(needle[i], quats[i, 1])) for i in range(N_TICKS)]


def scipy_slerp_call(rng: np.random.Generator):
    """The reference: one plain `scipy.spatial.transform.Slerp` evaluation per call, at a
    new α each time."""
    slerp = Slerp([0.0, 1.0], Rotation.from_quat(rng.standard_normal((2, 4))))
    alphas = itertools.cycle(rng.random(N_TICKS).tolist())
    return lambda: slerp(next(alphas))


def bench_tick(
    pipeline: DualArmCommandPipeline,
    pairs: list[tuple[Pose, Pose]],
    reference,
    measured: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """``(tick, reference)`` samples (ns): submit + tick, then one ``reference()`` call,
    interleaved so that both see the same machine load. With ``measured``, the gate is
    given the previous tick's executed targets as the measured poses (an arm one tick
    behind)."""
    ticks, references = np.empty(len(pairs)), np.empty(len(pairs))
    clock = time.perf_counter_ns
    submit, tick = pipeline.submit, pipeline.tick
    probe_measured, needle_measured = pipeline.probe_queue.current, pipeline.needle_queue.current
    for i, (probe, needle) in enumerate(pairs):
        t0 = clock()
        submit(probe, needle)
        result = tick(probe_measured, needle_measured) if measured else tick()
        t1 = clock()
        reference()
        references[i] = clock() - t1
        ticks[i] = t1 - t0
        if measured:
            probe_measured.position[:] = result.probe.position
            needle_measured.position[:] = result.needle.position
    return ticks, references


def _loadavg() -> float:
    """The 1-minute load average (processes), or NaN where /proc/loadavg is missing."""
    try:
        with open("/proc/loadavg") as f:
            return float(f.read().split()[0])
    except OSError:
        return float("nan")


def measure() -> dict:
    rng = np.random.default_rng(0)
    apart, colliding = commands(rng, 0.25), commands(rng, 0.0)
    slerp = scipy_slerp_call(rng)
    bench_tick(make_pipeline(), apart, slerp)  # warm-up
    tick, reference = bench_tick(make_pipeline(), apart, slerp)
    pipeline_only, pipeline_reference = bench_tick(make_pipeline(PassingGate()), apart, slerp)
    cases = {
        "tick": tick,
        "blocked_tick": bench_tick(make_pipeline(), colliding, slerp)[0],
        "swept_tick": bench_tick(make_pipeline(), apart, slerp, measured=True)[0],
        "pipeline_only": pipeline_only,
        "scipy_slerp": reference,
    }
    figures = {}
    for name, samples in cases.items():
        p50, p99 = _percentiles_us(samples)
        figures[f"{name}_p50_us"] = round(p50, 2)
        figures[f"{name}_p99_us"] = round(p99, 2)
    figures["tick_p50_over_scipy_slerp"] = round(
        figures["tick_p50_us"] / figures["scipy_slerp_p50_us"], 3
    )
    figures["pipeline_only_p50_over_scipy_slerp"] = round(
        figures["pipeline_only_p50_us"] / _percentiles_us(pipeline_reference)[0], 3
    )
    figures["budget_1khz_fraction_p99"] = round(figures["tick_p99_us"] / 1000.0, 4)
    return figures


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--load",
        action="store_true",
        help="run CPU-burning child processes during the measurement",
    )
    parser.add_argument(
        "--burners",
        type=int,
        default=os.cpu_count() or 1,
        help="how many with --load (default: one per core)",
    )
    args = parser.parse_args(argv)
    loadavg_before = _loadavg()
    burners = []
    try:
        if args.load:
            burners = [
                subprocess.Popen([sys.executable, "-c", BURN]) for _ in range(max(1, args.burners))
            ]
            time.sleep(0.5)  # let them take the cores
        figures = measure()
    finally:
        for burner in burners:
            burner.kill()
            burner.wait()
    # "none added": this command burnt no CPU; other work may still load the machine (see
    # the load averages).
    load = f"{len(burners)} CPU-burning processes added" if burners else "none added"
    print(
        json.dumps(
            {
                "benchmark": "control_tick",
                "ticks": N_TICKS,
                "load": load,
                "cores": os.cpu_count(),
                "loadavg_1min_before": loadavg_before,
                "loadavg_1min_after": _loadavg(),
                **figures,
            }
        )
    )


if __name__ == "__main__":
    main()
