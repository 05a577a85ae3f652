"""Why a policy stalls in scanning or alignment: `daiss-eval` with the phase tracker's tests logged.

    python examples/tracker_diagnosis.py --config_path=configs/eval_sim.yaml \
        --policy.path=CKPT --eval.n_episodes=3 --seed=1000 --output_dir=outputs/diag

Takes every `daiss-eval` argument (one env: ``--eval.batch_size=1``, the default, so the
tracker runs in this process) and records, frame by frame, the two tests that end the
phases a policy gets stuck in (`PhaseTracker`, phases.py):

* scanning (1 → 2), the stable-view test `PhaseTracker.last_view_check`: the lesion
  visible, its lateral offset from the centre line (mm), the probe's net speed over the
  view window (mm/s), the lesion's frame-to-frame jitter (mm). A search problem shows as
  the lesion rarely visible, a precision one as visible but off centre, an unsteady probe
  as the speed above its limit.
* alignment (2 → 3), the needle-convergence test: the needle tip's distance from the
  planned entry (mm) and its offset from the entry in the probe frame (lateral x,
  elevation y, depth z, mm), the tip's distance from the imaging plane (mm) and the needle
  axis' angle to it (deg). A needle held short of the entry shows as a large distance with
  the plane tests passing; one beside the plane as the plane distance or angle failing.

At the end it prints one JSON line of the distributions beside the tracker's limits,
alignment also per episode; the frames go to ``<output_dir>/tracker_frames.json``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from lerobot_daiss import phases
from lerobot_daiss.evaluation import policy_eval
from lerobot_daiss.geometry.quaternion import to_matrix

scan_frames: list[dict] = []
align_frames: list[dict] = []
_episode = -1
_reset = phases.PhaseTracker.reset
_update = phases.PhaseTracker.update
_needle_converged = phases.PhaseTracker._needle_converged


def _mm(x: float) -> float | None:
    return None if np.isnan(x) else round(1e3 * float(x), 3)


def _logged_reset(tracker: phases.PhaseTracker) -> None:
    global _episode
    _episode += 1
    _reset(tracker)


def _logged_update(tracker: phases.PhaseTracker, *args, **kwargs) -> phases.Phase:
    """`PhaseTracker.update`, keeping the frame's `ViewCheck` (in mm) when it made one."""
    tracker.last_view_check = None
    phase = _update(tracker, *args, **kwargs)
    check = tracker.last_view_check
    if check is not None:
        scan_frames.append(
            {
                "episode": _episode,
                "visible": check.visible,
                "stable": check.stable,
                "offset_mm": _mm(check.offset),
                "speed_mm_s": _mm(check.speed),
                "jitter_mm": _mm(check.jitter),
            }
        )
    return phase


def _logged_needle_converged(tracker: phases.PhaseTracker, probe, needle, entry) -> bool:
    """`PhaseTracker._needle_converged`, keeping its three quantities (mm, deg)."""
    converged = _needle_converged(tracker, probe, needle, entry)
    probe_rot = to_matrix(probe.quat)
    tip = np.asarray(needle.position, float)
    offset = probe_rot.T @ (tip - np.asarray(entry, float))
    normal = probe_rot[:, 1]
    axis = to_matrix(needle.quat)[:, 2]
    align_frames.append(
        {
            "episode": _episode,
            "converged": converged,
            "entry_mm": _mm(np.linalg.norm(offset)),
            "entry_offset_probe_mm": [_mm(v) for v in offset],
            "plane_mm": _mm(abs(normal @ (tip - np.asarray(probe.position, float)))),
            "plane_angle_deg": round(float(np.degrees(np.arcsin(min(1.0, abs(normal @ axis))))), 3),
        }
    )
    return converged


def _percentiles(values: list[float | None]) -> dict:
    kept = np.array([v for v in values if v is not None])
    if not kept.size:
        return {"n": 0}
    p10, p50, p90 = np.percentile(kept, [10, 50, 90])
    return {"n": int(kept.size), "p10": round(p10, 2), "p50": round(p50, 2), "p90": round(p90, 2)}


def scanning_summary(limits: phases.PhaseTrackerConfig) -> dict:
    visible = [f for f in scan_frames if f["visible"]]
    centred = [f for f in visible if f["offset_mm"] <= 1e3 * limits.max_target_offset]
    return {
        "scanning_frames": len(scan_frames),
        "lesion_visible": len(visible),
        "centred": len(centred),
        "centred_and_slow": sum(
            f["speed_mm_s"] is not None and f["speed_mm_s"] <= 1e3 * limits.max_probe_speed
            for f in centred
        ),
        "stable_view": sum(f["stable"] for f in scan_frames),
        "offset_mm": _percentiles([f["offset_mm"] for f in visible]),
        "probe_speed_mm_s": _percentiles([f["speed_mm_s"] for f in scan_frames]),
        "jitter_mm": _percentiles([f["jitter_mm"] for f in visible]),
        "limits_mm": {
            "offset": 1e3 * limits.max_target_offset,
            "speed_per_s": 1e3 * limits.max_probe_speed,
            "jitter": 1e3 * limits.max_target_jitter,
        },
    }


def _alignment_of(frames: list[dict], limits: phases.PhaseTrackerConfig) -> dict:
    entry_ok = [f["entry_mm"] <= 1e3 * limits.max_entry_distance for f in frames]
    plane_ok = [f["plane_mm"] <= 1e3 * limits.max_plane_distance for f in frames]
    angle_ok = [f["plane_angle_deg"] <= np.degrees(limits.max_plane_angle) for f in frames]
    closest = min(frames, key=lambda f: f["entry_mm"])
    return {
        "frames": len(frames),
        "entry_ok": int(sum(entry_ok)),
        "plane_ok": int(sum(plane_ok)),
        "angle_ok": int(sum(angle_ok)),
        "converged": int(sum(f["converged"] for f in frames)),
        "entry_mm": _percentiles([f["entry_mm"] for f in frames]),
        "plane_mm": _percentiles([f["plane_mm"] for f in frames]),
        "plane_angle_deg": _percentiles([f["plane_angle_deg"] for f in frames]),
        "closest_entry_offset_probe_mm": closest["entry_offset_probe_mm"],
        "last_entry_offset_probe_mm": frames[-1]["entry_offset_probe_mm"],
    }


def alignment_summary(limits: phases.PhaseTrackerConfig) -> dict:
    if not align_frames:
        return {"alignment_frames": 0}
    episodes = sorted({f["episode"] for f in align_frames})
    return {
        **_alignment_of(align_frames, limits),
        "per_episode": {
            e: _alignment_of([f for f in align_frames if f["episode"] == e], limits)
            for e in episodes
        },
        "limits": {
            "entry_mm": 1e3 * limits.max_entry_distance,
            "plane_mm": 1e3 * limits.max_plane_distance,
            "plane_angle_deg": float(np.degrees(limits.max_plane_angle)),
        },
    }


def main() -> None:
    phases.PhaseTracker.reset = _logged_reset
    phases.PhaseTracker.update = _logged_update
    phases.PhaseTracker._needle_converged = _logged_needle_converged
    try:
        policy_eval.main()
    finally:
        phases.PhaseTracker.reset = _reset
        phases.PhaseTracker.update = _update
        phases.PhaseTracker._needle_converged = _needle_converged
    out = next((a.split("=", 1)[1] for a in sys.argv if a.startswith("--output_dir=")), ".")
    frames = {"scanning": scan_frames, "alignment": align_frames}
    Path(out, "tracker_frames.json").write_text(json.dumps(frames))
    limits = phases.PhaseTrackerConfig()
    print(json.dumps({"scanning": scanning_summary(limits)}))
    print(json.dumps({"alignment": alignment_summary(limits)}))


if __name__ == "__main__":
    main()
