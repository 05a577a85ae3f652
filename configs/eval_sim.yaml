# daiss-eval --config_path=configs/eval_sim.yaml --policy.path=checkpoints/phase_act_sim
# (or lerobot-eval with the same arguments: daiss-eval runs LeRobot's evaluation, then writes
# daiss_eval.json and daiss_eval_episodes.csv beside its eval_info.json).
# Seeds: demonstrations are recorded on seeds 0…N-1, 1000-1009 are for tuning, and the
# reported results use 2000-2049, which neither training nor tuning ever saw.
env:
  type: daiss
eval:
  n_episodes: 50
  batch_size: 1
seed: 2000
output_dir: outputs/eval/phase_act
