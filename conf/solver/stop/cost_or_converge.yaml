# The default stop rule (docs/stop_rules.md): cost <= f_target (the expert's median plan cost on
# the training tracks), or COBYLA's own convergence at trust radius rhoend from one rhobeg for
# every start (torchrl_warmstart.mpc.stop.CostOrConverge). Training tracks, seed 0, cap 100:
# previous |xte| 0.0296 m (cost rule 0.0283) at 43.7 evaluations per solve (cost: 63.8)
rule: cost_or_converge
f_target: 0.453
rhobeg: 0.1
rhoend: 0.005
