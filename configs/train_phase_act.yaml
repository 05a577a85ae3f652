# lerobot-train --config_path=configs/train_phase_act.yaml \
#     --dataset.repo_id=daiss/sim_demos --dataset.root=<local dataset dir>
# PhaseACT at its defaults on CPU; the dynamic mask weighs scanning and insertion (phases 1, 3)
# twice as much as the transit phases, as the paper does. Offline: no hub push, no run tracking.
# Videos decode with torchcodec when FFmpeg's libraries are installed (make's set-up
# installs them where it can), else with PyAV.
dataset:
  repo_id: daiss/sim_demos
policy:
  type: phase_act
  device: cpu
  push_to_hub: false
  phase_loss_weights: [1.0, 2.0, 1.0, 2.0]
  use_phase_head: true
output_dir: outputs/train/phase_act
steps: 20000
batch_size: 16
num_workers: 2
log_freq: 100
save_freq: 5000
seed: 1000
# Trackio (LeRobot's run tracker) is off; --trackio.enable=true keeps runs in the local
# database (`trackio show`): push_to_hub is false, nothing leaves the machine.
trackio:
  enable: false
  push_to_hub: false
