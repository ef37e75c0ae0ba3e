# @package _global_
# The pendulum pipeline (expert data -> BC -> DDPG + gated DAgger -> evaluation) in well
# under a minute on CPU (CI): train on the default and heavy pendulums, zero-shot on long.
defaults:
  - override /env: pendulum
  - override /solver: pendulum_mppi
  - override /expert: pendulum_mppi

exp_name: pendulum_smoke
expert:
  num_samples: 500
  iterations: 3
  # the DAgger gate's threshold, rad of mean plan angle error to the upright. The expert's
  # own plans on the training pendulums (the 400 pairs of this experiment): 25th percentile
  # 0.08 rad (held upright), median 1.33 rad (any plan of the swing is far from upright).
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
  tracks: ${env.train_scenes}
  zero_shot_tracks: ${env.test_scenes}
  caps: [128]
