# @package _global_
# The whole pipeline in about 40 s on generated tracks (CI runs it).
exp_name: smoke
env:
  train_tracks: [generated_0, generated_1]
  test_tracks: [generated_2]
expert:
  max_evals: 80
solver:
  max_evals: 60
  reward_mode: evals
data:
  num_pairs: 400
  shard_size: 100
  n_workers: 1
  dir: ${hydra:runtime.output_dir}/expert_data
bc:
  epochs: 5
policy:
  hidden: [64, 64]
  critic_hidden: [64, 64]
collector:
  frames_per_batch: 100
  total_frames: 300
  max_episode_steps: 200
  checkpoint_every: 50
  critic_warmup_frames: 100
buffer:
  batch_size: 64
eval:
  caps: [60]
  max_steps: 150
