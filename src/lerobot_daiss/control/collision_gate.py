"""Safety level 2: inter-arm collision avoidance with bounding capsules, over the tracking lag.

Model, in the common frame (the FR3 base). Each arm is a few capsules, each a segment
fixed in its tool-tip frame plus a radius:

* its arm cylinder: the arm's distal segment and the tool's mount, radius ``r``, the same
  for both arms (the paper's cylinder);
* its tool capsules, each with its own radius: the probe's head, the needle's shaft
  (`CommandPathConfig.probe_tool`, ``needle_tool``, sized on the simulated tools).

A pair of poses is safe when every capsule ``i`` of one arm and ``j`` of the other are at
least ``r_i + r_j + c_ij`` apart (segment distance). ``c_ij = c`` when either is an arm
cylinder, so the arm cylinders keep the paper's rule ``d_min ≥ 2r + c``; between two tool
capsules ``c_ij = c_tool`` (``tool_clearance``). The tools have a clearance of their own
because they work side by side: in an in-plane insertion the needle shaft passes about a
millimetre under the edge of the probe's face (1.1–2.8 mm in the scripted clinician's
seeds 0–10, simulated), so a tool clearance of 1 cm would forbid the procedure; the
default ``c_tool = 0`` keeps the tools' capsules from touching.

Tracking lag. An arm is not on its target: it lags it by millimetres while it moves and by
a fraction of one while the probe presses on tissue. Given the measured tool-tip poses
(`filter`'s ``probe_measured``, ``needle_measured``), the gate checks each candidate target
with the volume its tool sweeps on its way there from where it is. With
``Δ = p_target − p_measured`` split into ``k`` along a capsule's axis ``u`` and ``Δ⊥``
across it, and ``θ`` the angle between the measured and the target orientation, the
capsule ``(A, B, r_i)`` at the target is replaced by::

    (A − max(k, 0) u − Δ⊥/2,  B − min(k, 0) u − Δ⊥/2,  r_i + ‖Δ⊥‖/2 + 2 sin(θ/2) ρ_i)

(``ρ_i``: the capsule's farthest point from the tip). It holds every pose of the capsule
on the way if the tool tip moves on the straight line from its measured position to the
target and its orientation on the rotation between the two, each at any pace. Real
tracking strays from that line (servo paths curve: by up to 2 mm at 4 mm of lag in the
simulated shaft sweeps of ``daiss-safety-eval``), so a pair with an arm cylinder must also
be ``‖Δ_probe‖ + ‖Δ_needle‖`` farther apart: each tool may stray by its whole lag.

Guarantee, and its assumption: if until the next tick each tool stays within that
allowance of its straight path to the target (the tools against each other: on it), the
measured arm cylinders keep c from the other arm and the measured tools keep ``c_tool``;
each tick starts again from the new measured poses. The tools get no allowance against
each other because the in-plane insertion has no room for it: the probe presses 0.6–0.9 mm
short of its target while the needle passes 1.1 mm from its face. Not covered: a tool
straying farther (a push, an overshoot). Without measured poses a target is checked as if
the arm were on it.

Decision. The gate tries (new probe, new needle), then (new probe, held needle), then
(held probe, new needle), and otherwise holds both. Every pair it executes passes the
check above, except when both arms hold: the held pair is returned as it is, its margin
with the current lag (``d_min``) then possibly below ``2r + c``.

Approach margin (hysteresis). A candidate that brings the tools closer than the held pair
(the static distance of the two tools' hull capsules, below) must also keep
``approach_margin`` h in hand on its arm-cylinder pairs; one that does not may use it. Why:
each step is charged its whole length against c (the arm allowance), so an arm held with
less than one step of margin could never move again, even straight away from the other
arm (``daiss-safety-eval``: 8 of 200 manoeuvres ended held, 180 once a held arm restarted
from rest and crept up to the clearance). Approaches now stop h short of c, and a held arm
moving off needs its first step (`TargetQueue` restarts a held arm from rest: 0.17 mm) and
both arms' residual lags (below 1 mm) to fit in h. A coarse check in plain
floats comes first (each arm's capsules inside one hull capsule on its tool axis): arms
far apart pass it without the exact one. The exact check takes every capsule pair of every
candidate pair in one `SegmentDistances` call (exact to rounding).

Allocation: `filter` allocates nothing in steady state (tests/control/test_tick_allocations.py).
Its arrays, their views and its `GateResult` are made once; numpy runs only on contiguous
arrays of one shape or with 0-d operands (a broadcast, strided or Python-float operand, a
reduction, ``where=`` or a gufunc such as ``np.vecdot`` would allocate an iterator or
buffers), broadcasting only in ``np.copyto``; and the plain-float code has no loops over
tuples (each allocates its iterator).

The gate filters one pair per control tick and keeps no goals. What happens to a held
arm's goal is the command pipeline's decision (`DualArmCommandPipeline.tick`): it is kept,
and the arm resumes toward it once the path is clear.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from lerobot_daiss.geometry.pose import Pose
from lerobot_daiss.geometry.segments import (
    ComponentDot,
    SegmentDistances,
    segment_distance_floats,
    segment_distances,
)
from lerobot_daiss.geometry.transform import check_rigid_transform

CAPSULE_COLUMNS = ("x0", "y0", "z0", "x1", "y1", "z1", "radius")
"""One tool capsule: its segment's end points (m, tool-tip frame) and radius (m)."""

_NEW, _HELD = 0, 1
"""Candidate slots: the commanded target, the last executed one."""

_HULL_LAG = 1.0 + 2.0 / math.sqrt(3.0)
"""Lag multiple by which the coarse check inflates a hull: a swept capsule reaches at most
``(2/√3) ‖Δ‖`` beyond the capsule at its target (``√(k² + ‖Δ⊥‖²/4) + ‖Δ⊥‖/2``, largest at
``‖Δ⊥‖ = ‖Δ‖/2``), and the arm allowance adds ``‖Δ‖``."""


_ZERO, _HALF = np.array(0.0), np.array(0.5)
"""0-d operands (a Python float one would be made an array on every call)."""

_PROBE_HELD = np.array([1, 1, 0], dtype=np.int64)
_NEEDLE_HELD = np.array([1, 0, 1], dtype=np.int64)
_BOTH_HELD = np.array([1, 1, 1], dtype=np.int64)
"""Increments of the held counts (any arm, the probe, the needle) per outcome."""


@dataclass(slots=True)
class GateResult:
    """The pair `CollisionGate.filter` executes. The gate reuses this one object: it holds
    until the next `filter` call; copy what you keep (the poses are the caller's, or the
    held ones, by reference)."""

    probe: Pose
    """Probe tool-tip target to execute (FR3 base frame)."""
    needle: Pose
    """Needle tool-tip target to execute (Panda base frame)."""
    d_min: float
    """Margin of the executed pair as a centre distance (m): the smallest
    ``gap_ij − c_ij`` over its capsule pairs (swept over the lag, with the arm allowance)
    plus ``2r + c``; for two arm cylinders and no lag, their centre-segment distance (the
    paper's ``d_min``). A lower bound of it when the gate's coarse check already cleared the
    pair (`CollisionGate.filter`). ≥ ``2r + c`` for an executed pair unless both arms hold."""
    probe_blocked: bool
    """The probe is held on its last safe target instead of the commanded one."""
    needle_blocked: bool
    """The needle is held on its last safe target instead of the commanded one."""


class UnsafeStartError(ValueError):
    """The pair the gate is reset to already violates a clearance (arm cylinders closer
    than ``2r + c``, or tool capsules closer than their clearance)."""


class CollisionGate:
    """Blocks tool-tip target pairs whose bounding capsules would come too close."""

    def __init__(
        self,
        probe_segment,
        needle_segment,
        radius: float,
        clearance: float,
        fr3_T_panda,
        probe_tool=(),
        needle_tool=(),
        tool_clearance: float = 0.0,
        approach_margin: float = 0.003,
        enabled: bool = True,
    ):
        """Arm cylinders: ``probe_segment``, ``needle_segment`` ``(2, 3)`` end points (m) in
        each tool-tip frame, ``radius`` r and ``clearance`` c (m). Tool capsules:
        ``probe_tool``, ``needle_tool`` rows ``(x0, y0, z0, x1, y1, z1, radius)`` (m, tool-tip
        frame; none: that tool is not modelled), ``tool_clearance`` (m) between the two
        tools' capsules; ``approach_margin`` h (m, module docstring). ``fr3_T_panda``: 4×4
        pose of the Panda base in the FR3 base.
        ``enabled=False``: the gate executes every pair and checks nothing (``d_min`` inf),
        to measure what it prevents."""
        self.enabled = bool(enabled)
        self.radius = check_length(radius, "radius")
        self.clearance = check_length(clearance, "clearance")
        self.tool_clearance = check_length(tool_clearance, "tool_clearance")
        self.approach_margin = check_length(approach_margin, "approach_margin")
        self.threshold = 2.0 * self.radius + self.clearance
        t = check_rigid_transform(fr3_T_panda, "fr3_T_panda")
        self._panda_rot = t[:3, :3].copy()
        self._panda_pos = t[:3, 3].copy()
        self._panda = (*t[:3, :3].ravel().tolist(), *t[:3, 3].tolist())
        """``fr3_T_panda`` in plain floats: the rotation row by row, then the translation."""
        self._panda_rows = self._panda[:9]
        self._probe = _ArmCapsules(
            check_segment(probe_segment, "probe_segment"),
            self.radius,
            check_capsules(probe_tool, "probe_tool"),
        )
        self._needle = _ArmCapsules(
            check_segment(needle_segment, "needle_segment"),
            self.radius,
            check_capsules(needle_tool, "needle_tool"),
        )
        np_, nn = len(self._probe.radii), len(self._needle.radii)
        self.pair_clearance = np.full((np_, nn), self.clearance)
        """``c_ij`` (m) of each (probe capsule, needle capsule) pair; capsule 0 of each arm
        is its arm cylinder, then its tool capsules in order."""
        self.pair_clearance[1:, 1:] = self.tool_clearance
        self.pair_clearance.flags.writeable = False
        self._coarse_clearance = max(self.clearance, self.tool_clearance)
        # The exact check's batch, every capsule pair of every candidate pair: axes (probe
        # capsule, needle capsule, probe slot, needle slot); the views below are made once.
        batch = (np_, nn, 2, 2)
        arm_pairs = np.zeros((np_, nn))
        arm_pairs[0, :] = arm_pairs[:, 0] = 1.0
        self._arm_pairs = np.broadcast_to(arm_pairs[:, :, None, None], batch).copy()
        """1 for the pairs with an arm cylinder: they allow for both tools' whole lags."""
        self._clearance4 = np.broadcast_to(self.pair_clearance[:, :, None, None], batch).copy()
        self._distances = SegmentDistances(batch)
        arm_p, arm_n = self._probe, self._needle
        self._end_points = (
            *(end.transpose(2, 1, 0)[:, None, :, None] for end in arm_p.swept),
            *(end.transpose(2, 1, 0)[None, :, None, :] for end in arm_n.swept),
        )
        """The swept capsules' end points ``(…, 3)`` broadcast to the batch: probe end 0, 1,
        needle end 0, 1."""
        self._probe_radii4 = arm_p.swept_radii.T[:, None, :, None]
        self._needle_radii4 = arm_n.swept_radii.T[None, :, None, :]
        self._lag_sum = np.zeros((2, 2))
        """Probe slot's lag + needle slot's lag (m), per candidate pair."""
        self._lag_sum4 = self._lag_sum[None, None]
        self._margins = np.empty(batch)
        self._scratch = np.empty(batch)
        rows = self._margins.reshape(np_ * nn, 2, 2)
        self._folds = _halving_folds(rows)
        self._block = rows[0]
        """``block[probe slot, needle slot]`` once `_folds` have folded the rows onto it."""
        self._arm_margins = (self._margins[0], self._margins[1:, 0])
        """The margins of the pairs with an arm cylinder: the probe's with every needle
        capsule, every probe tool capsule with the needle's."""
        arm_rows = np.empty((np_ + nn - 1, 2, 2))
        self._arm_rows = (arm_rows[:nn], arm_rows[nn:])
        self._arm_folds = _halving_folds(arm_rows)
        self._arm_block = arm_rows[0]
        """``arm_block[probe slot, needle slot]``: the smallest arm-cylinder pair margin."""
        self._result = GateResult(None, None, math.inf, False, False)
        self._held: tuple[Pose, Pose] | None = None
        self._counts = np.zeros(3, dtype=np.int64)
        """`blocked_count`, `probe_blocked_count`, `needle_blocked_count` (in an array: a
        Python int above 256 is a new object at every increment)."""

    @property
    def blocked_count(self) -> int:
        """Filtered pairs (control ticks, in the pipeline) in which at least one arm was held."""
        return int(self._counts[0])

    @property
    def probe_blocked_count(self) -> int:
        """Filtered pairs in which the probe was held."""
        return int(self._counts[1])

    @property
    def needle_blocked_count(self) -> int:
        """Filtered pairs in which the needle was held."""
        return int(self._counts[2])

    @property
    def probe_radii(self) -> np.ndarray:
        """Radii (m) of the probe's capsules: its arm cylinder, then its tool capsules."""
        return self._probe.radii

    @property
    def needle_radii(self) -> np.ndarray:
        """Radii (m) of the needle's capsules: its arm cylinder, then its tool capsules."""
        return self._needle.radii

    def capsules(self, probe: Pose, needle: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Both arms' capsule segments ``(n, 2, 3)`` in the FR3 base frame (arm cylinder
        first); radii in `probe_radii`, `needle_radii`."""
        probe_rot = np.array(_rotation(_unit(probe.quat))).reshape(3, 3)
        needle_rot = self._panda_rot @ np.array(_rotation(_unit(needle.quat))).reshape(3, 3)
        needle_pos = self._panda_rot @ np.asarray(needle.position, dtype=float) + self._panda_pos
        return (
            self._probe.placed(probe_rot, np.asarray(probe.position, dtype=float)),
            self._needle.placed(needle_rot, needle_pos),
        )

    def segments(self, probe: Pose, needle: Pose) -> tuple[np.ndarray, np.ndarray]:
        """Both arm cylinders' centre segments ``(2, 3)`` in the FR3 base frame."""
        probe_capsules, needle_capsules = self.capsules(probe, needle)
        return probe_capsules[0], needle_capsules[0]

    def gaps(self, probe: Pose, needle: Pose) -> np.ndarray:
        """Surface gaps ``d_ij − r_i − r_j`` (m) of every (probe capsule, needle capsule)
        pair of this pair of poses, no lag: shape ``(len(probe_radii), len(needle_radii))``;
        the pair is safe where every gap is ≥ `pair_clearance`."""
        a, b = self.capsules(probe, needle)
        d = segment_distances(a[:, None, 0], a[:, None, 1], b[None, :, 0], b[None, :, 1])
        return d - self.probe_radii[:, None] - self.needle_radii[None, :]

    def distance(self, probe: Pose, needle: Pose) -> float:
        """The pair's margin as a centre distance (m), no lag: the smallest
        ``gap_ij − c_ij`` plus ``2r + c`` (for arm cylinders alone: their ``d_min``)."""
        return float((self.gaps(probe, needle) - self.pair_clearance).min()) + self.threshold

    def reset(self, probe: Pose, needle: Pose) -> float:
        """Hold this (measured) pair; raises `UnsafeStartError` if it is already unsafe.
        Returns its margin as a centre distance (m), as `distance` (inf when disabled)."""
        if not self.enabled:
            self._held = (probe, needle)
            self._place(_HELD, probe, needle)
            return math.inf
        margins = self.gaps(probe, needle) - self.pair_clearance
        i, j = np.unravel_index(np.argmin(margins), margins.shape)
        d = float(margins[i, j]) + self.threshold
        if not margins[i, j] >= 0.0:
            gap = margins[i, j] + self.pair_clearance[i, j]
            raise UnsafeStartError(
                f"start pair: {_capsule_name('probe', i)} and {_capsule_name('needle', j)} "
                f"are {gap * 1e3:.1f} mm apart, below their "
                f"{self.pair_clearance[i, j] * 1e3:.1f} mm clearance"
                + (f" (below 2r + c = {self.threshold * 1e3:.1f} mm)" if i == j == 0 else "")
                + "; move the arms apart before enabling teleoperation"
            )
        self._held = (probe, needle)
        self._place(_HELD, probe, needle)
        return d

    @property
    def held(self) -> tuple[Pose, Pose]:
        """The last safe pair (what the arms hold when a command is blocked)."""
        if self._held is None:
            raise RuntimeError("the collision gate has no safe pair yet: call reset() first")
        return self._held

    def filter(
        self,
        probe: Pose,
        needle: Pose,
        probe_measured: Pose | None = None,
        needle_measured: Pose | None = None,
    ) -> GateResult:
        """The pair to execute for a commanded pair (module docstring); the measured
        tool-tip poses (same frames: probe FR3 base, needle Panda base) sweep each
        candidate over its arm's lag, None: that arm is taken to be on its target.

        A coarse check first: each arm's capsules lie in one hull capsule, and if the two
        hulls, inflated by each lag and turn, clear the larger clearance, the new pair passes
        without the exact check; ``d_min`` is then that bound (a lower bound).
        """
        held_probe, held_needle = self.held
        if not self.enabled:
            self._held = (probe, needle)
            return self._executed(probe, needle, math.inf, False, False)
        arm_p, arm_n = self._probe, self._needle
        self._place(_NEW, probe, needle)
        if probe_measured is None:
            arm_p.no_lag()
        else:
            arm_p.measure(probe_measured.quat, _floats3(probe_measured.position))
        if needle_measured is None:
            arm_n.no_lag()
        else:
            arm_n.measure(needle_measured.quat, self._in_fr3(needle_measured.position))

        coarse = arm_p.hull_distance(arm_n) - self._coarse_clearance
        if coarse >= 0.0:
            arm_p.keep_new()
            arm_n.keep_new()
            self._held = (probe, needle)
            return self._executed(probe, needle, coarse + self.threshold, False, False)

        # The first safe pair of (new, new), (new, held), (held, new); a margin ≥ 0 is False
        # for NaN (a NaN pose): then both hold.
        block = self._exact_margins()
        counts = self._counts
        held_gap = arm_p.static_hull_gap(_HELD, arm_n, _HELD)
        if (margin := block.item(_NEW, _NEW)) >= 0.0 and self._may(_NEW, _NEW, held_gap):
            probe_ok = needle_ok = True
        elif (margin := block.item(_NEW, _HELD)) >= 0.0 and self._may(_NEW, _HELD, held_gap):
            probe_ok, needle_ok = True, False
            np.add(counts, _NEEDLE_HELD, out=counts)
        elif (margin := block.item(_HELD, _NEW)) >= 0.0 and self._may(_HELD, _NEW, held_gap):
            probe_ok, needle_ok = False, True
            np.add(counts, _PROBE_HELD, out=counts)
        else:
            np.add(counts, _BOTH_HELD, out=counts)
            margin = block.item(_HELD, _HELD)
            return self._executed(held_probe, held_needle, margin + self.threshold, True, True)
        if probe_ok:
            arm_p.keep_new()
        if needle_ok:
            arm_n.keep_new()
        executed_probe = probe if probe_ok else held_probe
        executed_needle = needle if needle_ok else held_needle
        self._held = (executed_probe, executed_needle)
        return self._executed(
            executed_probe, executed_needle, margin + self.threshold, not probe_ok, not needle_ok
        )

    def _may(self, probe_slot: int, needle_slot: int, held_gap: float) -> bool:
        """Whether a candidate pair with a margin ≥ 0 may be executed: it keeps the approach
        margin on its arm-cylinder pairs, or it does not bring the tools closer than the
        held pair's ``held_gap`` (module docstring)."""
        if self._arm_block.item(probe_slot, needle_slot) >= self.approach_margin:
            return True
        return self._probe.static_hull_gap(probe_slot, self._needle, needle_slot) >= held_gap

    def _executed(
        self, probe: Pose, needle: Pose, d_min: float, probe_blocked: bool, needle_blocked: bool
    ) -> GateResult:
        """The reused result, filled in."""
        result = self._result
        result.probe, result.needle, result.d_min = probe, needle, d_min
        result.probe_blocked, result.needle_blocked = probe_blocked, needle_blocked
        return result

    def _place(self, slot: int, probe: Pose, needle: Pose) -> None:
        """Put candidate ``slot`` of both arms at these targets (each arm's base frame)."""
        quat = _unit(probe.quat)
        self._probe.set(slot, quat, _rotation(quat), _floats3(probe.position))
        quat = _unit(needle.quat)
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = _rotation(quat)
        p0, p1, p2, p3, p4, p5, p6, p7, p8 = self._panda_rows
        rot = (  # fr3_R_panda @ panda_R_tip, row by row
            p0 * r0 + p1 * r3 + p2 * r6,
            p0 * r1 + p1 * r4 + p2 * r7,
            p0 * r2 + p1 * r5 + p2 * r8,
            p3 * r0 + p4 * r3 + p5 * r6,
            p3 * r1 + p4 * r4 + p5 * r7,
            p3 * r2 + p4 * r5 + p5 * r8,
            p6 * r0 + p7 * r3 + p8 * r6,
            p6 * r1 + p7 * r4 + p8 * r7,
            p6 * r2 + p7 * r5 + p8 * r8,
        )
        self._needle.set(slot, quat, rot, self._in_fr3(needle.position))

    def _in_fr3(self, position) -> tuple[float, float, float]:
        """A position in the Panda base, in the FR3 base (plain floats)."""
        x, y, z = _floats3(position)
        p = self._panda
        return (
            p[0] * x + p[1] * y + p[2] * z + p[9],
            p[3] * x + p[4] * y + p[5] * z + p[10],
            p[6] * x + p[7] * y + p[8] * z + p[11],
        )

    def _exact_margins(self) -> np.ndarray:
        """``block[probe slot, needle slot]``: the smallest margin over the capsule pairs of
        each candidate pair, the capsules swept over the lag (module docstring)."""
        arm_p, arm_n = self._probe, self._needle
        arm_p.sweep()
        arm_n.sweep()
        margins, scratch = self._margins, self._scratch
        p0, p1, q0, q1 = self._end_points
        np.subtract(self._distances(p0, p1, q0, q1), self._clearance4, out=margins)
        np.copyto(scratch, self._probe_radii4)
        margins -= scratch
        np.copyto(scratch, self._needle_radii4)
        margins -= scratch
        lag_sum, probe_lag, needle_lag = self._lag_sum, arm_p.lag, arm_n.lag
        lag_sum[_NEW, _NEW] = probe_lag[_NEW] + needle_lag[_NEW]
        lag_sum[_NEW, _HELD] = probe_lag[_NEW] + needle_lag[_HELD]
        lag_sum[_HELD, _NEW] = probe_lag[_HELD] + needle_lag[_NEW]
        lag_sum[_HELD, _HELD] = probe_lag[_HELD] + needle_lag[_HELD]
        np.copyto(scratch, self._lag_sum4)
        scratch *= self._arm_pairs
        margins -= scratch
        cylinder_rows, tool_rows = self._arm_rows
        cylinder_margins, tool_margins = self._arm_margins
        np.copyto(cylinder_rows, cylinder_margins)
        np.copyto(tool_rows, tool_margins)
        _fold(self._arm_folds)
        _fold(self._folds)
        return self._block


def _fold(folds: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Apply `_halving_folds`' folds in order (allocates nothing)."""
    i = 0
    while i < len(folds):  # (not a for loop: its iterator would be allocated)
        lo, hi = folds[i]
        np.minimum(lo, hi, out=lo)
        i += 1


def _halving_folds(rows: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """View pairs ``(lo, hi)`` of ``rows`` ``(m, …)``: after ``np.minimum(lo, hi, out=lo)``
    for each in order, ``rows[0]`` holds the minimum over the first axis (each fold takes
    the last ⌊m/2⌋ rows onto the first; a reduction would allocate its iterator)."""
    folds, m = [], len(rows)
    while m > 1:
        half = m // 2
        folds.append((rows[:half], rows[m - half : m]))
        m -= half
    return folds


class _ArmCapsules:
    """One arm's capsules (arm cylinder first) at its two candidate targets (new, held),
    in the common frame, with the lag from the measured pose.

    The placed and swept capsules are kept components first, ``(3, 2, n)`` = (x, y, z;
    slot; capsule), so that `sweep` runs numpy only on contiguous arrays of one shape: it
    allocates nothing (module docstring)."""

    def __init__(self, segment: np.ndarray, radius: float, tool: np.ndarray):
        local = np.concatenate((segment[None], tool[:, :6].reshape(-1, 2, 3)))
        self.radii = np.concatenate(([radius], tool[:, 6]))
        self.radii.flags.writeable = False
        n = len(self.radii)
        self._a0, self._a1 = local[:, 0].copy(), local[:, 1].copy()
        axis = self._a1 - self._a0
        self._axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
        self._reach = np.linalg.norm(local, axis=2).max(axis=1) + self.radii
        """Farthest point (m) of each capsule from the tool tip, about which it turns."""
        # The hull: one capsule on the tool's z axis holding them all (a capsule's points
        # are within its radius of its segment, whose distance from the axis is largest at
        # an end point).
        z = local[:, :, 2]
        self._hull_z = (float(z.min()), float(z.max()))
        self._hull_radius = float(
            (np.hypot(local[:, :, 0], local[:, :, 1]).max(axis=1) + self.radii).max()
        )
        self._hull_reach = max(abs(self._hull_z[0]), abs(self._hull_z[1])) + self._hull_radius
        # Per candidate slot: the pose in plain floats (the coarse check's), copied into
        # arrays only when the exact check runs (`sweep`), and its lag.
        self.quat = [(1.0, 0.0, 0.0, 0.0)] * 2
        self.tip = [(0.0, 0.0, 0.0)] * 2
        self.zaxis = [(0.0, 0.0, 1.0)] * 2
        self.rotation = [(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)] * 2
        """Each slot's rotation, tool-tip frame to the common frame (9 floats, row by row)."""
        self.rot = np.empty((2, 3, 3))
        """`rotation` in an array (written by `sweep`)."""
        self.pos = np.empty((2, 3))
        """Each slot's tool tip (m, common frame)."""
        self._rot_slots, self._pos_slots = list(self.rot), list(self.pos)
        self.lag = [0.0, 0.0]
        """``‖p_target − p_measured‖`` (m) of each slot (0 without a measured pose)."""
        self.chord = [0.0, 0.0]
        """``2 sin(θ/2)`` of each slot's angle to the measured orientation."""
        self._measured = (0.0, 0.0, 0.0)
        # Placing: product[j, r, k, s, i] = rot[s, k, j] point_r[i, j], for the points
        # r = each capsule's end 0, end 1 and axis (tool-tip frame), summed over j.
        points = np.stack((self._a0, self._a1, self._axis)).transpose(2, 0, 1)  # (j, r, i)
        self._points = np.broadcast_to(points[:, :, None, None, :], (3, 3, 3, 2, n)).copy()
        self._rot_spread = self.rot.transpose(2, 1, 0)[:, None, :, :, None]
        self._product = np.empty((3, 3, 3, 2, n))
        self._product_j = list(self._product)
        self._placed = np.empty((3, 3, 2, n))
        """``(r, k, s, i)``: end 0, end 1 (common frame) and axis of each slot's capsules."""
        self._end0, self._end1, self.axis = self._placed
        self._pos_spread = self.pos.T[:, :, None]
        self._tips = np.empty((3, 2, n))
        """Each slot's tool tip, per capsule."""
        self._measured_array = np.empty(3)
        self._measured_spread = self._measured_array[:, None, None]
        self._dot = ComponentDot((2, n))
        self._lag_vec = np.empty((3, 2, n))
        self._along = np.empty((2, n))
        self._along3 = np.empty((3, 2, n))
        self._shift = np.empty((3, 2, n))
        self._across = np.empty((2, n))
        self._extend = np.empty((2, n))
        self.swept = np.empty((2, 3, 2, n))
        """``(end, k, s, i)``: end points of the capsules swept over the lag (common frame)."""
        self._swept0, self._swept1 = self.swept
        self.swept_radii = np.empty((2, n))
        self._radii2 = np.broadcast_to(self.radii, (2, n)).copy()
        self._reach2 = np.broadcast_to(self._reach, (2, n)).copy()
        self._chord2 = np.empty((2, n))
        self._chord_rows = list(self._chord2)

    def placed(self, rot: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """Capsule end points ``(n, 2, 3)`` for a tool-tip pose (allocates; not the tick's
        path)."""
        return np.stack((self._a0 @ rot.T + pos, self._a1 @ rot.T + pos), axis=1)

    def set(self, slot: int, quat, rot: tuple, tip: tuple) -> None:
        """Candidate ``slot`` at a target: unit quaternion (arm's base frame), rotation
        (9 floats, row by row) and tip (common frame)."""
        self.quat[slot] = quat
        self.tip[slot] = tip
        self.zaxis[slot] = (rot[2], rot[5], rot[8])
        self.rotation[slot] = rot

    def keep_new(self) -> None:
        """The new candidate was executed: it is the held one from now on."""
        self.quat[_HELD], self.tip[_HELD], self.zaxis[_HELD], self.rotation[_HELD] = (
            self.quat[_NEW],
            self.tip[_NEW],
            self.zaxis[_NEW],
            self.rotation[_NEW],
        )

    def no_lag(self) -> None:
        self.lag[0] = self.lag[1] = self.chord[0] = self.chord[1] = 0.0
        self._measured = None

    def measure(self, quat, tip: tuple[float, float, float]) -> None:
        """Each slot's lag from the measured pose (tip in the common frame, quaternion in
        the arm's base frame like the slots': only the angle between them matters)."""
        w, x, y, z = _unit(quat)
        self._measured = tip
        self.lag[_NEW] = math.dist(self.tip[_NEW], tip)
        self.chord[_NEW] = _chord(self.quat[_NEW], w, x, y, z)
        self.lag[_HELD] = math.dist(self.tip[_HELD], tip)
        self.chord[_HELD] = _chord(self.quat[_HELD], w, x, y, z)

    def hull_distance(self, other: _ArmCapsules) -> float:
        """Lower bound of the new pair's margin plus the larger clearance (m): the two
        hulls' gap, each hull inflated by `_HULL_LAG` times its lag (the swept path and the
        arm allowance) and by its turn (``2 sin(θ/2)`` times its reach)."""
        return (
            self.static_hull_gap(_NEW, other, _NEW)
            - self._hull_radius
            - other._hull_radius
            - _HULL_LAG * (self.lag[_NEW] + other.lag[_NEW])
            - self.chord[_NEW] * self._hull_reach
            - other.chord[_NEW] * other._hull_reach
        )

    def static_hull_gap(self, slot: int, other: _ArmCapsules, other_slot: int) -> float:
        """Distance (m) between the centre segments of this arm's hull capsule at ``slot``'s
        target and the other arm's at ``other_slot``'s, without lag: how close the two
        tools are there."""
        (lo, hi), (olo, ohi) = self._hull_z, other._hull_z
        t, a = self.tip[slot], self.zaxis[slot]
        u, b = other.tip[other_slot], other.zaxis[other_slot]
        return segment_distance_floats(
            (t[0] + lo * a[0], t[1] + lo * a[1], t[2] + lo * a[2]),
            (t[0] + hi * a[0], t[1] + hi * a[1], t[2] + hi * a[2]),
            (u[0] + olo * b[0], u[1] + olo * b[1], u[2] + olo * b[2]),
            (u[0] + ohi * b[0], u[1] + ohi * b[1], u[2] + ohi * b[2]),
        )[0]

    def sweep(self) -> None:
        """Both slots' capsules at their targets, swept over the lag from the measured
        pose (module docstring)."""
        _write_slot(
            self._rot_slots[_NEW], self._pos_slots[_NEW], self.rotation[_NEW], self.tip[_NEW]
        )
        _write_slot(
            self._rot_slots[_HELD], self._pos_slots[_HELD], self.rotation[_HELD], self.tip[_HELD]
        )
        product = self._product
        np.copyto(product, self._rot_spread)
        product *= self._points
        j0, j1, j2 = self._product_j
        placed, tips = self._placed, self._tips
        np.add(j0, j1, out=placed)
        placed += j2  # the points rotated
        np.copyto(tips, self._pos_spread)
        end0, end1, axis = self._end0, self._end1, self.axis
        end0 += tips
        end1 += tips
        swept0, swept1 = self._swept0, self._swept1
        if self._measured is None:
            np.copyto(swept0, end0)
            np.copyto(swept1, end1)
            np.copyto(self.swept_radii, self._radii2)
            return
        m = self._measured_array
        m[0], m[1], m[2] = self._measured
        lag, along, along3, shift = self._lag_vec, self._along, self._along3, self._shift
        np.copyto(lag, self._measured_spread)
        np.subtract(tips, lag, out=lag)  # Δ per slot
        self._dot(axis, lag, along)  # k per capsule
        np.copyto(along3, along)
        np.multiply(axis, along3, out=shift)
        np.subtract(lag, shift, out=shift)  # Δ⊥
        across, extend = self._across, self._extend
        self._dot(shift, shift, across)
        np.sqrt(across, out=across)  # ‖Δ⊥‖
        np.multiply(shift, _HALF, out=shift)
        np.subtract(end0, shift, out=swept0)
        np.subtract(end1, shift, out=swept1)
        np.maximum(along, _ZERO, out=extend)  # end 0 back by max(k, 0) u
        np.copyto(along3, extend)
        along3 *= axis
        swept0 -= along3
        np.minimum(along, _ZERO, out=extend)  # end 1 on by −min(k, 0) u
        np.copyto(along3, extend)
        along3 *= axis
        swept1 -= along3
        radii = self.swept_radii
        chord0, chord1 = self._chord_rows
        np.multiply(across, _HALF, out=radii)
        radii += self._radii2
        chord0.fill(self.chord[_NEW])
        chord1.fill(self.chord[_HELD])
        np.multiply(self._chord2, self._reach2, out=extend)
        radii += extend


def _write_slot(r: np.ndarray, p: np.ndarray, rot: tuple, tip: tuple) -> None:
    """A slot's rotation (9 floats, row by row) and tip into its arrays ``(3, 3)``, ``(3,)``."""
    r[0, 0], r[0, 1], r[0, 2], r[1, 0], r[1, 1], r[1, 2], r[2, 0], r[2, 1], r[2, 2] = rot
    p[0], p[1], p[2] = tip


def _chord(q, w: float, x: float, y: float, z: float) -> float:
    """``2 sin(θ/2)``, θ the angle between the unit quaternions ``q`` and ``(w, x, y, z)``:
    how far (per metre from the tip) a point moves between the two rotations. From
    ``e = ‖q ∓ q'‖ = 2 sin(θ/4)`` (the nearer sign), as ``2 sin(θ/2) = 2 e √(1 − e²/4)``:
    no cancellation."""
    qw, qx, qy, qz = q
    sign = 1.0 if qw * w + qx * x + qy * y + qz * z >= 0.0 else -1.0
    dw, dx, dy, dz = qw - sign * w, qx - sign * x, qy - sign * y, qz - sign * z
    e2 = dw * dw + dx * dx + dy * dy + dz * dz
    rest = 1.0 - 0.25 * e2
    return 2.0 * math.sqrt(e2) * math.sqrt(rest if rest > 0.0 else 0.0)


def _rotation(quat) -> tuple[float, ...]:
    """Rotation matrix (9 floats, row by row) of a unit quaternion ``(qw, qx, qy, qz)``."""
    w, x, y, z = quat
    return (
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )


def _unit(quat) -> tuple[float, float, float, float]:
    """A quaternion, normalised, in plain floats (a NaN one stays NaN: the gate then holds)."""
    if type(quat) is np.ndarray and quat.shape == (4,):
        w, x, y, z = quat.item(0), quat.item(1), quat.item(2), quat.item(3)
    else:
        w, x, y, z = quat
        w, x, y, z = float(w), float(x), float(y), float(z)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not norm > 0.0:
        return math.nan, math.nan, math.nan, math.nan
    return w / norm, x / norm, y / norm, z / norm


def _floats3(position) -> tuple[float, float, float]:
    if type(position) is np.ndarray and position.shape == (3,):
        return position.item(0), position.item(1), position.item(2)
    x, y, z = position
    return float(x), float(y), float(z)


def check_length(value, name: str) -> float:
    """A non-negative finite length (m); ValueError naming ``name`` otherwise."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a non-negative length in metres, got {value!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a non-negative length in metres, got {value}")
    return value


def check_segment(segment, name: str) -> np.ndarray:
    """An arm cylinder's centre segment: two distinct finite 3-D points ``(2, 3)`` (m)."""
    try:
        array = np.asarray(segment, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is None or array.shape != (2, 3) or not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be two finite 3-D points, shape (2, 3); got {segment}")
    if not np.linalg.norm(array[1] - array[0]) > 0.0:
        raise ValueError(f"{name} has zero length (both end points {array[0].tolist()})")
    return array


def check_capsules(rows, name: str) -> np.ndarray:
    """Tool capsules, one row ``(x0, y0, z0, x1, y1, z1, radius)`` each (m): finite, the end
    points distinct, the radius positive; ``(k, 7)``, possibly ``k = 0``. ValueError naming
    ``name`` and the row otherwise."""
    try:
        array = np.asarray(rows, dtype=float)
    except (TypeError, ValueError):
        array = None
    if array is not None and array.size == 0:
        return np.empty((0, 7))
    if array is None or array.ndim != 2 or array.shape[1] != len(CAPSULE_COLUMNS):
        raise ValueError(
            f"{name} must be rows of {len(CAPSULE_COLUMNS)} numbers "
            f"({', '.join(CAPSULE_COLUMNS)}, m), got {rows}"
        )
    for i, row in enumerate(array):
        if not np.all(np.isfinite(row)):
            raise ValueError(f"{name}[{i}] has a non-finite value: {row.tolist()}")
        if not row[6] > 0.0:
            raise ValueError(f"{name}[{i}] radius must be positive (m), got {row[6]}")
        if not np.linalg.norm(row[3:6] - row[0:3]) > 0.0:
            raise ValueError(
                f"{name}[{i}] is a degenerate segment: both end points {row[0:3].tolist()}"
            )
    return array


def _capsule_name(arm: str, index: int) -> str:
    return f"the {arm} arm cylinder" if index == 0 else f"{arm} tool capsule {index - 1}"
