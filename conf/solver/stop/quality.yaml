# Quality target calibrated on the TRAINING tracks (Zandvoort, Sochi, Hockenheim): the
# median accumulated |xte| of the expert's plans (k = 5 blocking, cap 400 from zeros, no
# early stop) at 300 states visited in closed loop by the cap-100 previous-solution MPC
# (python -m torchrl_warmstart.problems.path_tracking.calibration --blocking 5; quantiles 0.25/0.5/0.75:
# 0.11/0.19/0.34 m; with the paper's 25 x 2: 0.17/0.30/0.50 m).
# A standing plan still passes it (accumulated |xte| 0), hence not the default.
rule: quality_below
threshold: 0.21         # m (the expert's median)
