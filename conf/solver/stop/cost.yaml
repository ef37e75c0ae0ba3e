# The previous default stop rule (until issue 19; solver/stop=cost). An absolute cost target (PRIMA's / SciPy's f_target), calibrated
# on the TRAINING tracks (Zandvoort, Sochi, Hockenheim): the median cost of the expert's
# plans (conf/expert/cobyla.yaml: cap 400 from zeros, trust radius 0.5, no stop rule; the
# configured cost: speed profile, k = 5 move blocking) at 300 states visited in closed
# loop by the cap-100 MPC (python -m torchrl_warmstart.calibrate; cost quantiles
# 0.25/0.5/0.75/0.9: 0.081/0.453/8.57/36.7; quality median 0.21 m).
# Why the default (closed-loop laps from rest on the training tracks and hairpin_0, cap 100):
# - a standing plan cannot meet it: from rest on a straight the speed term alone costs
#   25 * 0.1 * 10^2 = 250; the paper rule stops there at the first evaluation;
# - it bounds the tracking error: cost <= f_target implies sum xte^2 <= f_target / w_xte;
# - with the previous-solution start it needs the fewest evaluations at the same laps and
#   |xte| (measured at the 0.511 of an expert with trust radius 0.1): 60-72 evaluations per
#   step, 4/4 laps, |xte| 0.024-0.029 m; quality_and_cost (0.20 m and 0.511) needs 79-84 at |xte| 0.023-0.028 m (and the zeros start then also
#   completes Hockenheim, which it leaves at 46% under this rule).
rule: cost_below
f_target: 0.453
