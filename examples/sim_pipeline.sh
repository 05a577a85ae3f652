#!/usr/bin/env bash
# The whole learning loop on the embedded simulation, at a small scale:
#   record (daiss-sim-demos) → drop the unused cameras (lerobot-edit-dataset)
#   → train PhaseACT (lerobot-train) → evaluate it (daiss-eval = lerobot-eval + report).
# Usage: examples/sim_pipeline.sh [WORKDIR] [EPISODES] [STEPS] [EVAL_EPISODES]
# Defaults (6 episodes, 400 steps, 3 evaluation episodes) took 4 min 41 s on a 2-core CPU;
# the result is a working pipeline, not a useful policy (README, "Results" for that).
set -euo pipefail
WORK=${1:-outputs/pipeline}
EPISODES=${2:-6}
STEPS=${3:-400}
EVAL_EPISODES=${4:-3}
BIN=${VENV_BIN:-.venv/bin}
export HF_HUB_OFFLINE=1 MUJOCO_GL=${MUJOCO_GL:-egl} OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}

rm -rf "$WORK"
mkdir -p "$WORK"
"$BIN/daiss-sim-demos" --dataset.root="$WORK/demos" --dataset.repo_id=daiss/sim_demos \
    --dataset.num_episodes="$EPISODES" --robot.sim.seed=0
# PhaseACT's default inputs are the ultrasound image, the state and the plan: a copy of the
# dataset without the three external cameras spares decoding them at every training step.
"$BIN/lerobot-edit-dataset" --repo_id=daiss/sim_demos --root="$WORK/demos" \
    --new_repo_id=daiss/sim_demos_us --new_root="$WORK/demos_us" \
    --operation.type=remove_feature --operation.feature_names='["observation.images.probe_wrist","observation.images.needle_wrist","observation.images.overhead"]'
"$BIN/lerobot-train" --config_path=configs/train_phase_act.yaml \
    --dataset.repo_id=daiss/sim_demos_us --dataset.root="$WORK/demos_us" \
    --steps="$STEPS" --save_freq="$STEPS" --log_freq=50 --output_dir="$WORK/train"
"$BIN/daiss-eval" --config_path=configs/eval_sim.yaml \
    --policy.path="$WORK/train/checkpoints/last/pretrained_model" \
    --eval.n_episodes="$EVAL_EPISODES" --output_dir="$WORK/eval"
