# lerobot-train --config_path=configs/train_phase_act.yaml \
#     --dataset.repo_id=daiss/sim_demos --dataset.root=<local dataset dir>
# PhaseACT sized for this CPU: ultrasound, state, plan and tool motion in; the external cameras
# are off (--policy.external_cameras='[observation.images.overhead]' adds one). Tool positions
# are predicted relative to the measured tool tips (LeRobot's relative-action steps), with
# their own statistics. The dynamic mask weighs scanning and insertion (phases 1, 3) twice as
# much as the transit phases, as the paper does. Offline: no hub push, no run tracking.
dataset:
  repo_id: daiss/sim_demos
policy:
  type: phase_act
  device: cpu
  push_to_hub: false
  phase_loss_weights: [1.0, 2.0, 1.0, 2.0]
  use_phase_head: true
  use_relative_actions: true
  history_offsets: [5, 15]
output_dir: outputs/train/phase_act
steps: 20000
batch_size: 16
num_workers: 1
log_freq: 100
save_freq: 2000
seed: 1000
# Trackio (LeRobot's run tracker) is off; --trackio.enable=true keeps runs in the local
# database (`trackio show`): push_to_hub is false, nothing leaves the machine.
trackio:
  enable: false
  push_to_hub: false
