# Fits a 2-core CPU (README "Reproducing the paper" has the measured wall time).
# COBYLA: the f1_cobyla experiment as it is (15k expert pairs, 10k fine-tuning frames) and
# full laps at both caps: under the default solver (move blocking 5, the calibrated
# cost stop) a solve takes about 1 ms, so a full lap (~2000 steps) takes seconds.
# MPPI: exp/nav_mppi as it is (its CPU scale: a 1000 x 5 expert, 4000 pairs, 3000 frames).
name: default
overrides:
  f1_cobyla: ["eval.caps=[100,200]"]
  nav_mppi: []
