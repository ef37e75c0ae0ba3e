# @package _global_
# Behaviour cloning only (no fine-tuning: the loss group is unused).
ablation:
  name: no_rl
  bc: true
  rl: false
  extra_rl_time_from_collection: false
