# lerobot-train --config_path=configs/train_act.yaml \
#     --dataset.repo_id=daiss/sim_demos --dataset.root=<local dataset dir>
# LeRobot's own ACT on the same data, for the side-by-side comparison with PhaseACT
# (configs/train_phase_act.yaml): same steps, batch and seed. ACT's ResNet-18 backbone is
# trained from scratch here (no weight download: pretrained_backbone_weights is null).
dataset:
  repo_id: daiss/sim_demos
policy:
  type: act
  device: cpu
  push_to_hub: false
  pretrained_backbone_weights: null
output_dir: outputs/train/act
steps: 20000
batch_size: 8
num_workers: 1
log_freq: 50
save_freq: 500
seed: 1000
# Trackio (LeRobot's run tracker) is off; --trackio.enable=true keeps runs in the local
# database (`trackio show`): push_to_hub is false, nothing leaves the machine.
trackio:
  enable: false
  push_to_hub: false
