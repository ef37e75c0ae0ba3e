# @package _global_
# The purely self-supervised method (issue 19): no BC, no DAgger, no expert labels at
# all; the policy learns from the plan cost of its own guesses on the states it visits
# (log(J + eps), loss.cost_lambda = 1). Like no_bc it gets extra training time equal to
# the expert data-collection time of the full method.
ablation:
  name: self_supervised
  bc: false
  rl: true
  extra_rl_time_from_collection: true
loss:
  actor_objective: cost
  cost_lambda: 1.0
  dagger: false
