# @package _global_
# The paper's MPPI navigation domain: 4 train maps, zero-shot on 6 test maps
defaults:
  - override /env: nav
  - override /solver: mppi
  - override /expert: mppi

exp_name: nav_mppi
expert:
  num_samples: 1000        # 8.8 ms per solve on one CPU thread (2000 x 10: 34 ms)
  iterations: 5
data:
  num_pairs: 4000          # about 50 s with 2 workers (docs/guide.md)
  shard_size: 250
collector:
  total_frames: 3000       # each frame: a K = 200 MPPI solve, plus an expert solve when gated
  critic_warmup_frames: 1000
  max_episode_steps: 300   # 30 s at dt 0.1
eval:
  scenes: ${env.train_maps}
  zero_shot_scenes: ${env.test_maps}
  caps: [200]              # MPPI samples per iteration K
  max_steps: null
