# @package _global_
# Ours: BC pretraining, then DDPG fine-tuning with the gated DAgger loss
ablation:
  name: full
  bc: true
  rl: true
  extra_rl_time_from_collection: false
loss:
  lambda_: 0.02
  dagger: true
