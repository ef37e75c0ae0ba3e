# @package _global_
# The navigation pipeline in about a minute on CPU (CI): 2 train maps, a small expert.
defaults:
  - override /env: nav
  - override /solver: mppi
  - override /expert: mppi

exp_name: nav_smoke
env:
  train_maps: [straight_0, curved_2]
  test_maps: [straight_100]
solver:
  num_samples: 64
  device: cpu
expert:
  num_samples: 256
  iterations: 3
data:
  num_pairs: 200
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
  total_frames: 200
  max_episode_steps: 100
  checkpoint_every: 50
  critic_warmup_frames: 100
buffer:
  batch_size: 64
eval:
  scenes: ${env.train_maps}
  zero_shot_scenes: ${env.test_maps}
  caps: [64]
  max_steps: 200           # 20 s: zeros needs ~14 s from rest
