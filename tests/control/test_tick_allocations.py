"""The control tick allocates nothing in steady state (issue #13, item 9).

Counted, never timed. Per call, the bytes tracemalloc sees allocated above what was live
when the call began (its peak; any allocation in the call raises it, even one freed before
the call returns), and over 1000 calls the net change of live blocks
(`sys.getallocatedblocks`). Python's free lists (floats, small tuples) hand out recycled
objects without allocating, so tracemalloc does not count them, and rightly: they cost no
allocator call.

The pipeline's own steps are measured with `ReferenceKeepingGate`, a stand-in that allocates
nothing and, like the real gate, keeps the poses it executed by reference (so the hold
tests can catch a pipeline writing over a held pose); the last tests measure the real
`CollisionGate`, configured as the simulation's (`CommandPathConfig`), on both of its
paths: the coarse check that lets arms far apart pass, and the exact capsule check.
"""

import gc
import itertools
import sys
import tracemalloc

import numpy as np
import pytest

from lerobot_daiss.control import (
    CollisionGate,
    CommandPathConfig,
    DualArmCommandPipeline,
    TargetQueue,
    WorkspaceLimits,
)
from lerobot_daiss.geometry import Pose, make_transform, quaternion

CALLS = 1000
DOWN = np.array([0.0, 1.0, 0.0, 0.0])
BOX = ([0.2, -0.4, 0.05], [0.8, 0.4, 0.6])


def allocations(call, calls: int = CALLS) -> tuple[int, int]:
    """``(bytes, blocks)``: the most bytes one call allocated (transiently or not), and the
    net change of live memory blocks over ``calls`` calls, after a warm-up.

    Both counts are process-wide, so while measuring this thread keeps the GIL (a switch
    interval of minutes: the calls never block): another thread, such as pytest-xdist's
    channel, cannot allocate or free in between."""
    for _ in range(200):
        call()
    gc.disable()
    switch_interval = sys.getswitchinterval()
    sys.setswitchinterval(600.0)
    try:
        tracemalloc.start()
        try:
            reset_peak, traced = tracemalloc.reset_peak, tracemalloc.get_traced_memory
            most = 0
            for _ in itertools.repeat(None, calls):
                reset_peak()
                call()
                current, peak = traced()
                most = max(most, peak - current)
        finally:
            tracemalloc.stop()
        # The GIL does not cover frees of blocks another thread handed over (a clean-clone
        # run under workers read -5); a call that keeps a block leaves >= `calls` every
        # time, so up to three tries, the first that reads 0 standing.
        for _ in range(3):
            blocks = _net_blocks(call, calls) - _net_blocks(lambda: None, calls)
            if blocks == 0:
                break
        return most, blocks
    finally:
        sys.setswitchinterval(switch_interval)
        gc.enable()


def _net_blocks(call, calls: int) -> int:
    before = sys.getallocatedblocks()
    for _ in itertools.repeat(None, calls):
        call()
    return sys.getallocatedblocks() - before


class _Gated:
    __slots__ = ("d_min", "needle", "needle_blocked", "probe", "probe_blocked")


class ReferenceKeepingGate:
    """Stands in for `CollisionGate` without allocating: executes every pair, or holds the
    needle on the pose it last executed (``hold_needle``). Like the real gate it keeps the
    executed poses by reference and returns them while it holds, so a pipeline that
    overwrote a held pose would be caught by the hold tests below."""

    def __init__(self, hold_needle: bool = False):
        self.hold_needle = hold_needle
        self.result = _Gated()
        self.held: tuple[Pose, Pose] | None = None

    def reset(self, probe: Pose, needle: Pose) -> float:
        self.held = (probe, needle)
        return 1.0

    def filter(self, probe: Pose, needle: Pose, probe_measured=None, needle_measured=None):
        result = self.result
        held_needle = self.held[1]
        result.probe, result.probe_blocked = probe, False
        if self.hold_needle:
            result.needle, result.needle_blocked = held_needle, True
        else:
            result.needle, result.needle_blocked = needle, False
        result.d_min = 1.0
        self.held = (result.probe, result.needle)
        return result


def start_poses() -> tuple[Pose, Pose]:
    return Pose(np.array([0.5, -0.1, 0.3]), DOWN), Pose(np.array([0.5, 0.1, 0.3]), DOWN)


def make_pipeline(gate) -> DualArmCommandPipeline:
    probe, needle = start_poses()
    return DualArmCommandPipeline(
        TargetQueue(probe, 1e-3, 1 / 60),
        TargetQueue(needle, 1e-3, 1 / 60),
        WorkspaceLimits(*BOX),
        WorkspaceLimits(*BOX),
        gate,
    )


def submitting(pipeline: DualArmCommandPipeline, commands: list[tuple[Pose, Pose]]):
    """A call submitting the next of ``commands`` (cycled). (Not ``submit(*pair)``: a call
    with ``*`` makes a bound-method object, an allocation of the test's own.)"""
    pairs = itertools.cycle(commands)
    submit = pipeline.submit

    def submit_next():
        probe, needle = next(pairs)
        submit(probe, needle)

    return submit_next


def jittered_commands(n: int = 64) -> list[tuple[Pose, Pose]]:
    """Command pairs a few mm about the start poses, tilted a little (float64 arrays, as
    every caller sends)."""
    rng = np.random.default_rng(0)
    probe, needle = start_poses()
    quats = quaternion.as_unit_quaternion(DOWN + 0.05 * rng.standard_normal((n, 2, 4)))
    return [
        (
            Pose(probe.position + 0.005 * rng.standard_normal(3), quats[i, 0]),
            Pose(needle.position + 0.005 * rng.standard_normal(3), quats[i, 1]),
        )
        for i in range(n)
    ]


def test_a_queue_step_allocates_nothing_mid_segment():
    """A long segment: every step measured interpolates."""
    probe, _ = start_poses()
    queue = TargetQueue(probe, 1e-3, 1 / 60, 0.01, 0.01)
    tilted = quaternion.as_unit_quaternion([0.1, 1.0, 0.2, 0.0])
    queue.push(Pose(np.array([0.79, 0.3, 0.59]), tilted))
    assert allocations(queue.step) == (0, 0)
    assert not queue.settled


def test_a_braking_queue_step_into_a_buffer_allocates_nothing():
    """The same towards a face of the box (every step brakes), written into a buffer."""
    probe, _ = start_poses()
    queue = TargetQueue(probe, 1e-3, 1 / 60, 0.01, 0.01, workspace=WorkspaceLimits(*BOX))
    tilted = quaternion.as_unit_quaternion([0.1, 1.0, 0.2, 0.0])
    queue.push(Pose(np.array([0.79, 0.3, 0.59]), tilted))
    out = Pose.buffer()
    assert allocations(lambda: queue.step(out)) == (0, 0)
    assert not queue.settled


def test_a_settled_queue_step_and_a_push_allocate_nothing():
    probe, _ = start_poses()
    queue = TargetQueue(probe, 1e-3, 1 / 60)
    assert allocations(queue.step) == (0, 0)
    target = Pose(np.array([0.52, -0.1, 0.31]), quaternion.as_unit_quaternion([0.1, 1, 0, 0]))
    assert allocations(lambda: queue.push_validated(target)) == (0, 0)
    assert allocations(lambda: queue.resume_from(target)) == (0, 0)


def test_submit_allocates_nothing():
    pipeline = make_pipeline(ReferenceKeepingGate())
    assert allocations(submitting(pipeline, jittered_commands())) == (0, 0)


def test_a_tick_of_the_pipeline_allocates_nothing_the_gate_aside():
    """Steady state at 1 kHz with a new command every tick (the benchmark's worst case):
    submit, then tick."""
    pipeline = make_pipeline(ReferenceKeepingGate())
    submit = submitting(pipeline, jittered_commands())

    def submit_and_tick():
        submit()
        pipeline.tick()

    assert allocations(pipeline.tick) == (0, 0)
    assert allocations(submit_and_tick) == (0, 0)


def test_a_tick_holding_an_arm_allocates_nothing_and_keeps_the_held_pose():
    """The gate holds the needle every tick: its queue resumes from the held pose each
    tick, and the held pose the gate returns is never written over."""
    gate = ReferenceKeepingGate(hold_needle=True)
    pipeline = make_pipeline(gate)
    submit = submitting(pipeline, jittered_commands())
    held = gate.held[1].copy()

    def submit_and_tick():
        submit()
        result = pipeline.tick()
        assert result.needle_blocked

    assert allocations(submit_and_tick) == (0, 0)
    result = pipeline.tick()
    np.testing.assert_array_equal(result.needle.position, held.position)
    np.testing.assert_array_equal(result.needle.quat, held.quat)
    assert not np.array_equal(result.probe.position, start_poses()[0].position)  # moving


FR3_T_PANDA = make_transform(quaternion.to_matrix([0.0, 0.0, 0.0, 1.0]), [1.0, 0.0, 0.0])
"""The Panda base 1 m along the FR3's x, facing it (a half turn about z)."""


def gated_pipeline(gap: float) -> tuple[DualArmCommandPipeline, CollisionGate]:
    """The real gate, tool capsules and lag sweep included; both tools pointing straight
    down, the needle ``gap`` (m) from the probe along the FR3's y."""
    gate = CommandPathConfig().gate(FR3_T_PANDA)
    probe, _ = start_poses()
    needle = Pose(np.array([0.5, 0.1 - gap, 0.3]), DOWN)  # Panda base: FR3 (0.5, gap − 0.1)
    pipeline = DualArmCommandPipeline(
        TargetQueue(probe, 1e-3, 1 / 60),
        TargetQueue(needle, 1e-3, 1 / 60),
        WorkspaceLimits(*BOX),
        WorkspaceLimits(*BOX),
        gate,
    )
    return pipeline, gate


def exact_checks_in_one_tick(pipeline, gate, *measured) -> int:
    """How many times the gate ran its exact capsule check in one tick (the test's
    premise: which of the gate's paths the measured ticks took)."""
    calls, exact = [], gate._exact_margins
    gate._exact_margins = lambda: calls.append(1) or exact()
    try:
        pipeline.tick(*measured)
    finally:
        del gate._exact_margins
    return len(calls)


@pytest.mark.parametrize(
    "gap, exact_checks",
    [(0.25, 0), (0.06, 1)],
    ids=["25 cm apart: the coarse check passes", "6 cm apart: the exact capsule check runs"],
)
def test_a_tick_with_the_collision_gate_allocates_nothing(gap, exact_checks):
    """Without and with the arms' measured poses (the lag sweep), each tick also taking a
    new command."""
    pipeline, gate = gated_pipeline(gap)
    probe, needle = pipeline.probe_queue.current, pipeline.needle_queue.current
    lagging = (
        Pose(probe.position + 0.001, probe.quat.copy()),
        Pose(needle.position - 0.001, needle.quat.copy()),
    )
    submit, tick = pipeline.submit, pipeline.tick
    probe_goal, needle_goal = probe.copy(), needle.copy()
    probe_measured, needle_measured = lagging

    def submit_and_tick():  # (bound methods and no ``*``: those would allocate, in the test)
        submit(probe_goal, needle_goal)
        tick(probe_measured, needle_measured)

    assert exact_checks_in_one_tick(pipeline, gate) == exact_checks
    assert exact_checks_in_one_tick(pipeline, gate, *lagging) == exact_checks
    assert allocations(pipeline.tick) == (0, 0)
    assert allocations(submit_and_tick) == (0, 0)
    assert not gate.blocked_count


def test_a_tick_the_collision_gate_holds_allocates_nothing():
    """The needle commanded into the probe every tick: the gate holds it each time."""
    pipeline, gate = gated_pipeline(0.05)
    probe, needle = pipeline.probe_queue.current.copy(), pipeline.needle_queue.current
    into_probe = Pose(needle.position + np.array([0.0, 0.02, 0.0]), needle.quat.copy())  # 3 cm
    submit, tick = pipeline.submit, pipeline.tick

    def submit_and_tick():
        submit(probe, into_probe)
        tick()

    assert allocations(submit_and_tick) == (0, 0)
    # Every call held the needle: 200 warm-up calls, then 1000 traced and 1000 counted.
    assert gate.needle_blocked_count == gate.blocked_count == 2200
    assert gate.probe_blocked_count == 0
