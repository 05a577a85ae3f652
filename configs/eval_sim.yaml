# lerobot-eval --config_path=configs/eval_sim.yaml \
#     --policy.path=outputs/train/phase_act/checkpoints/last/pretrained_model
# Held-out seeds: the demonstrations were recorded on seeds 0…N-1; evaluation starts at 1000.
env:
  type: daiss
eval:
  n_episodes: 10
  batch_size: 1
seed: 1000
output_dir: outputs/eval/phase_act
