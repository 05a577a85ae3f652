"""Why a policy stalls in scanning: `daiss-eval`, with the phase tracker's view test logged.

    python examples/scanning_diagnosis.py --config_path=configs/eval_sim.yaml \
        --policy.path=CKPT --eval.n_episodes=3 --seed=1000 --output_dir=outputs/diag

Takes every `daiss-eval` argument (one env: ``--eval.batch_size=1``, the default, so the
tracker runs in this process). On every scanning frame it records the tracker's own
stable-view test (`PhaseTracker.last_view_check`, phases.py) — the lesion visible, its
lateral offset from the centre line (mm), the probe's net speed over the view window
(mm/s), the frame-to-frame jitter of the lesion (mm) — and at the end prints one JSON line of their
distributions beside the tracker's limits; the frames go to ``<output_dir>/scan_frames.json``.
A search problem shows as the lesion rarely visible; a precision one as it visible but off
centre; an unsteady probe as the speed above its limit.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from lerobot_daiss import phases
from lerobot_daiss.evaluation import policy_eval

frames: list[dict] = []
_update = phases.PhaseTracker.update


def _logged_update(tracker: phases.PhaseTracker, *args, **kwargs) -> phases.Phase:
    """`PhaseTracker.update`, keeping the frame's `ViewCheck` (in mm) when it made one."""
    tracker.last_view_check = None
    phase = _update(tracker, *args, **kwargs)
    check = tracker.last_view_check
    if check is not None:

        def mm(x: float) -> float | None:
            return None if np.isnan(x) else 1e3 * x

        frames.append(
            {
                "visible": check.visible,
                "stable": check.stable,
                "offset_mm": mm(check.offset),
                "speed_mm_s": mm(check.speed),
                "jitter_mm": mm(check.jitter),
            }
        )
    return phase


def _percentiles(values: list[float | None]) -> dict:
    kept = np.array([v for v in values if v is not None])
    if not kept.size:
        return {"n": 0}
    p10, p50, p90 = np.percentile(kept, [10, 50, 90])
    return {"n": int(kept.size), "p10": round(p10, 2), "p50": round(p50, 2), "p90": round(p90, 2)}


def summary(limits: phases.PhaseTrackerConfig) -> dict:
    visible = [f for f in frames if f["visible"]]
    centred = [f for f in visible if f["offset_mm"] <= 1e3 * limits.max_target_offset]
    return {
        "scanning_frames": len(frames),
        "lesion_visible": len(visible),
        "centred": len(centred),
        "centred_and_slow": sum(
            f["speed_mm_s"] is not None and f["speed_mm_s"] <= 1e3 * limits.max_probe_speed
            for f in centred
        ),
        "stable_view": sum(f["stable"] for f in frames),
        "offset_mm": _percentiles([f["offset_mm"] for f in visible]),
        "probe_speed_mm_s": _percentiles([f["speed_mm_s"] for f in frames]),
        "jitter_mm": _percentiles([f["jitter_mm"] for f in visible]),
        "limits_mm": {
            "offset": 1e3 * limits.max_target_offset,
            "speed_per_s": 1e3 * limits.max_probe_speed,
            "jitter": 1e3 * limits.max_target_jitter,
        },
    }


def main() -> None:
    phases.PhaseTracker.update = _logged_update
    try:
        policy_eval.main()
    finally:
        phases.PhaseTracker.update = _update
    out = next((a.split("=", 1)[1] for a in sys.argv if a.startswith("--output_dir=")), ".")
    Path(out, "scan_frames.json").write_text(json.dumps(frames))
    print(json.dumps({"scanning_diagnosis": summary(phases.PhaseTrackerConfig())}))


if __name__ == "__main__":
    main()
