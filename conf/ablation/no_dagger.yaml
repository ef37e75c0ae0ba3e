# @package _global_
# BC + DDPG without the imitation term: lambda = 1 and the DAgger gate off.
ablation:
  name: no_dagger
  bc: true
  rl: true
  extra_rl_time_from_collection: false
loss:
  lambda_: 1.0
  dagger: false
