# Quality target calibrated on the TRAINING tracks (Zandvoort, Sochi, Hockenheim):
# the median accumulated |xte| of the expert's plans (COBYLA cap 400 from zeros, no early
# stop) at 300 states visited in closed loop by the cap-100 previous-solution MPC
# (python -m torchrl_warmstart.mpc.calibration; quantiles 0.25/0.5/0.75: 0.17/0.30/0.50 m).
# A standing plan still passes it (accumulated |xte| 0), hence not the default.
rule: quality_below
threshold: 0.30         # m
