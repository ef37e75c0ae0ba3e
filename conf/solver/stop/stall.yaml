# Stall: stop when the best cost improved by at most rel_tol (relative) over the last
# `window` evaluations (torchrl_warmstart.mpc.stop.Stall; O(1) per evaluation, a ring
# buffer). A start that is already optimal costs window + 1 evaluations; no absolute
# target, so it adapts to every state. Measured on the training tracks: docs/stop_rules.md.
rule: stall
rel_tol: 0.01
window: 10
