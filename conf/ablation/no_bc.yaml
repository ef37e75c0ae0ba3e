# @package _global_
# RL from scratch (DDPG + gated DAgger, no BC), with the expert data time as extra RL time
ablation:
  name: no_bc
  bc: false
  rl: true
  extra_rl_time_from_collection: true
loss:
  lambda_: 0.02
  dagger: true
