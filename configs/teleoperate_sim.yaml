# lerobot-teleoperate --config_path=configs/teleoperate_sim.yaml
# The sim leader (scripted clinician + emulated tracker) drives the sim follower; add
# --robot.live_view=true to watch it in Rerun (served on 127.0.0.1 only). display_data stays
# off: LeRobot's --display_data=true spawns a Rerun viewer listening on all interfaces.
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
