# The default stop rule. An absolute cost target (PRIMA's / SciPy's f_target), calibrated
# on the TRAINING tracks (Zandvoort, Sochi, Hockenheim): the median cost of the expert's
# plans (the solver group's COBYLA, k = 5 blocking, cap 400 from zeros, no early stop) at
# 300 states visited in closed loop by the cap-100 previous-solution MPC:
#   python -m torchrl_warmstart.mpc.calibration --blocking 5
# (cost quantiles 0.25/0.5/0.75: 0.024/0.059/0.176; with the paper's 25 x 2 driver and
# expert: 0.049/0.134/0.40). Recalibrate when the cost, the model or blocking change.
# Why the default (benchmarks/bench_stop.py --blocking 5: laps from rest on the training
# tracks, cap 100, k = 5, previous-solution start; evaluations per step, mean |xte|):
#   paper 93.8, 0.025-0.028 m | quality 76.6, 0.025-0.027 | quality_and_cost 80.5,
#   0.026-0.028 | cost 71.4, 0.026-0.028 m; 3/3 laps each (zeros start: 85.9 evaluations,
#   2/3 laps, as for every rule).
# - a standing plan cannot meet it: from rest the (v - v_ref)^2 term alone costs
#   25 * 0.01 * 10^2 = 25, while the paper rule stops there at the first evaluation;
# - it bounds the tracking error too: cost <= f_target implies sum xte^2 <= f_target / w_xte,
#   so accumulated |xte| <= sqrt(25 * 0.059 / 10) = 0.38 m;
# - of the calibrated rules it needs the fewest evaluations for the same laps and |xte|.
rule: cost_below
f_target: 0.059
