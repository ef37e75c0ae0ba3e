# @package _global_
# The paper's MPPI navigation domain: train on the 4 train maps, evaluate on those and
# zero-shot on the 6 test maps.
# Sized for a 2-core CPU (the 12 runs of an ablation multirun: 77.5 min of job time,
# about 40 min at 2 jobs, measured 2026-12-12):
# a 1000 x 5 expert (5x the samples, 5x the iterations of the MPC; on 5 curved_2 states it
# reached the plan costs of 2000 x 10 within 0.5% in 1/4 of the time), 4000 pairs and 3000
# fine-tuning frames. The paper's scale (2000 x 10 expert, 10k pairs, 10k frames) is the
# `full` budget of torchrl_warmstart.reproduce; it wants a GPU (solver.device: auto).
defaults:
  - override /env: nav
  - override /solver: mppi
  - override /expert: mppi

exp_name: nav_mppi
expert:
  num_samples: 1000        # 0.155 s per solve on one CPU thread (2000 x 10: 0.87 s)
  iterations: 5
data:
  num_pairs: 4000          # ~5 min with 2 workers
  shard_size: 250
collector:
  total_frames: 3000       # each frame: a K = 200 MPPI solve, plus an expert solve when gated
  critic_warmup_frames: 1000
  max_episode_steps: 300   # 30 s at dt 0.1
eval:
  tracks: ${env.train_maps}
  zero_shot_tracks: ${env.test_maps}
  caps: [200]              # MPPI samples per iteration K
  max_steps: null
