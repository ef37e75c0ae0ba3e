# @package _global_
# The point-mass pipeline end to end in seconds: python -m torchrl_warmstart.train
#   hydra.searchpath=[file://examples/point_mass/conf] +exp=point_mass  (PYTHONPATH=examples/point_mass)
defaults:
  - override /env: point_mass
  - override /solver: point_mass
  - override /expert: point_mass

exp_name: point_mass
data:
  num_pairs: 200
  shard_size: 100
  n_workers: 1
  dir: ${hydra:runtime.output_dir}/expert_data
bc:
  epochs: 10
policy:
  hidden: [32, 32]
  critic_hidden: [32, 32]
collector:
  frames_per_batch: 100
  total_frames: 200
  max_episode_steps: 100
  checkpoint_every: 100
  critic_warmup_frames: 100
buffer:
  batch_size: 64
eval:
  scenes: ${env.train_scenes}
  zero_shot_scenes: ${env.test_scenes}
  caps: [40]
