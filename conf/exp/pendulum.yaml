# @package _global_
# The pendulum swing-up (MPPI): 2 train variants (default, heavy), zero-shot on long.
# Default ablation: cost (chosen on the train variants, seed 0: steps to upright 0.88x
# previous's, against no_rl 0.91x and full 0.96x; docs/results/2026-12-25_pendulum/README.md)
defaults:
  - override /env: pendulum
  - override /solver: pendulum_mppi
  - override /expert: pendulum_mppi
  - override /ablation: cost

exp_name: pendulum
expert:
  # rad of mean plan angle error to the upright (expert plans: median 1.33)
  gate_threshold: 1.0
data:
  num_pairs: 4000
  shard_size: 500
collector:
  total_frames: 3000
  critic_warmup_frames: 1000
  max_episode_steps: 300   # 15 s at dt 0.05, the env's episode
eval:
  scenes: ${env.train_scenes}
  zero_shot_scenes: ${env.test_scenes}
  caps: [128]              # MPPI samples per iteration K
  max_steps: null
