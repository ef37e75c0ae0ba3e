# @package _global_
# The paper's COBYLA domain: train on 3 tracks, zero-shot on the other 7 (about 3 min on 2
# cores from a fresh clone)
# Default ablation: cost (the guess trained on the solver's own cost; 3 seeds, training tracks:
# 0.97x previous's evaluations at 0.77x its |xte|, where full, the paper's critic, took 1.10x /
# 0.93x on seed 0: docs/results/2026-12-17_three_seeds); ablation=full is the paper's path
defaults:
  - override /ablation: cost
exp_name: f1_cobyla
solver:
  reward_mode: evals       # deterministic reward: -n_evals/cap - |xte| (see README)
data:
  num_pairs: 15000
collector:
  total_frames: 10000
eval:
  caps: [100]
