# lerobot-record --config_path=configs/record_sim.yaml --dataset.root=data/daiss_sim_demos
# Sim demonstrations: the scripted clinician holds the two leader tools in front of an
# emulated NDI tracker; the follower is the embedded MuJoCo system. Each episode is one
# procedure on a new phantom (seed = robot.sim.seed + dataset episode index), started by
# lerobot-record's "Recording episode N" announcement. Offline: no hub push.
# Real time (40 s per episode); daiss-sim-demos records the same dataset faster, with these
# settings as its defaults (README, "Devices").
robot:
  type: daiss_follower
  backend: sim
  sim:
    seed: 0
teleop:
  type: daiss_leader
  backend: sim
  sim:
    seed: 0
dataset:
  repo_id: daiss/sim_demos
  no_stamp: true
  single_task: Insert the needle into the lesion under ultrasound guidance
  fps: 15
  episode_time_s: 40
  reset_time_s: 0
  num_episodes: 50
  video: true
  push_to_hub: false
display_data: false
play_sounds: false
