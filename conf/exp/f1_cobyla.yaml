# @package _global_
# The paper's COBYLA domain: train on 3 tracks, zero-shot on the other 7 (~1 h, 2 cores)
exp_name: f1_cobyla
solver:
  reward_mode: evals       # deterministic reward: -n_evals/cap - |xte| (see README)
data:
  num_pairs: 15000
collector:
  total_frames: 10000
eval:
  caps: [100]
