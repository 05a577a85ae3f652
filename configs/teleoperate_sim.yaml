# lerobot-teleoperate --config_path=configs/teleoperate_sim.yaml
# The sim leader (scripted clinician + emulated tracker) drives the sim follower; add
# --display_data=true to watch it in Rerun.
robot:
  type: daiss_follower
  backend: sim
  sim:
    seed: 0
teleop:
  type: daiss_leader
  backend: sim
fps: 15
teleop_time_s: 30
display_data: false
