# lerobot-record --config_path=configs/record_hardware.yaml --dataset.root=data/daiss_demos
# The real system: FR3 (probe) and Panda (needle) on their FCI addresses, the NDI Polaris
# on a serial port with one ROM file per leader tool, and LeRobot cameras (the ultrasound
# machine's video through a capture card). Edit the addresses, ports and camera indices.
robot:
  type: daiss_follower
  backend: franka
  franka:
    probe_arm:
      ip: 172.16.0.2
      model: fr3
    needle_arm:
      ip: 172.16.1.2
      model: panda
    cameras:
      ultrasound: {type: opencv, index_or_path: 0, width: 640, height: 480, fps: 30}
      probe_wrist: {type: intelrealsense, serial_number_or_name: "000000000001", width: 640, height: 480, fps: 30}
      needle_wrist: {type: intelrealsense, serial_number_or_name: "000000000002", width: 640, height: 480, fps: 30}
      overhead: {type: opencv, index_or_path: 2, width: 640, height: 480, fps: 30}
teleop:
  type: daiss_leader
  backend: ndi
  ndi:
    serial_port: /dev/ttyUSB0
    rom_files: [tools/probe.rom, tools/needle.rom]
  log_path: data/tracker_log.jsonl
dataset:
  repo_id: daiss/demos
  no_stamp: true
  single_task: Insert the needle into the lesion under ultrasound guidance
  fps: 15
  episode_time_s: 60
  reset_time_s: 30
  num_episodes: 20
  push_to_hub: false
play_sounds: false
