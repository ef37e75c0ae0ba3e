# Near an attainable per-state target: stop when cost <= (1 + rel_tol) * target + abs_tol,
# where target is a value head's prediction of the cost the expert reaches at the state
# (torchrl_warmstart.mpc.stop.NearTarget, the target carried by the query: StopTargetSolver).
# The head (torchrl_warmstart.problems.path_tracking.value) maps the observation to
# log(cost + 0.01), pinball loss at quantile 0.8, fit on 3000 expert (cap 400, zeros, rhobeg
# 0.5) costs at states of cap-100 previous-solution laps on the TRAINING tracks (Zandvoort,
# Sochi, Hockenheim, generated_0..2); held-out: 74% of expert costs at or below it, log
# correlation 0.78. Measured: docs/stop_rules.md.
rule: near_target
rel_tol: 0.25
abs_tol: 0.05
value_head: assets/value_heads/f1_cobyla_q80.pt
