# @package _global_
# The pendulum pipeline end to end in well under a minute on CPU (CI)
defaults:
  - override /env: pendulum
  - override /solver: pendulum_mppi
  - override /expert: pendulum_mppi

exp_name: pendulum_smoke
expert:
  num_samples: 500
  iterations: 3
  # rad of mean plan angle error to the upright (expert plans: median 1.33)
  gate_threshold: 1.0
data:
  num_pairs: 400
  shard_size: 100
  n_workers: 1
  dir: ${hydra:runtime.output_dir}/expert_data
bc:
  epochs: 20
policy:
  hidden: [64, 64]
  critic_hidden: [64, 64]
collector:
  frames_per_batch: 100
  total_frames: 200
  max_episode_steps: 100
  checkpoint_every: 50
  critic_warmup_frames: 100
buffer:
  batch_size: 64
eval:
  scenes: ${env.train_scenes}
  zero_shot_scenes: ${env.test_scenes}
  caps: [128]
