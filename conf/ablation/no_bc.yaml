# @package _global_
# RL from scratch (DDPG + gated DAgger, no BC); as in the paper it gets extra training time
# equal to the expert data-collection time of the full method.
ablation:
  name: no_bc
  bc: false
  rl: true
  extra_rl_time_from_collection: true
loss:
  lambda_: 0.02
  dagger: true
