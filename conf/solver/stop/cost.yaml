# The default stop rule. An absolute cost target (PRIMA's / SciPy's f_target), calibrated
# on the TRAINING tracks (Zandvoort, Sochi, Hockenheim): the median cost of the expert's
# plans (COBYLA cap 400 from zeros, no early stop) at 300 states visited in closed loop by
# the cap-100 previous-solution MPC (python -m torchrl_warmstart.mpc.calibration; cost
# quantiles 0.25/0.5/0.75: 0.049/0.134/0.40).
# Why the default (benchmarks/bench_stop.py, closed-loop laps from rest on the training
# tracks, cap 100, previous-solution start):
# - a standing plan cannot meet it: from rest the (v - v_ref)^2 term alone costs
#   25 * 0.01 * 10^2 = 25; the paper rule stops there at the first evaluation;
# - it also bounds the tracking error: cost <= f_target implies sum xte^2 <= f_target / w_xte,
#   so accumulated |xte| <= sqrt(25 * 0.134 / 10) = 0.58 m;
# - of the calibrated rules it needs the fewest evaluations for the same laps and |xte|
#   (k = 5 blocking: 50.3 evaluations per step vs 59.5 for quality_and_cost, 56.8 for
#   quality, 93.8 for paper; mean |xte| 0.027-0.030 m for all; 3/3 laps).
rule: cost_below
f_target: 0.134
