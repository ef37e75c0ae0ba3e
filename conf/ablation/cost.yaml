# @package _global_
# Ours with the solver's own cost as the actor objective (issue 19): BC pretraining, then
# fine-tuning on the plan cost of the guess, log(J + eps), through the problem's
# differentiable plan cost (a torch twin of the compiled kernel), with the gated DAgger
# term (loss.cost_lambda weighs the two; chosen on the training tracks only). No critic.
ablation:
  name: cost
  bc: true
  rl: true
  extra_rl_time_from_collection: false
loss:
  actor_objective: cost
  dagger: true
