# The paper's stop rule (Li et al.): the plan's accumulated |xte| below 0.1 m.
# Kept and always reported beside the default. Two flaws (issue 10): the expert's own
# cap-400 plans rarely meet it on the training tracks (their 25th percentile is 0.17 m
# with 25 x 2 variables, 0.11 m with k = 5 blocking: python -m
# torchrl_warmstart.problems.path_tracking.calibration), so nearly every solve runs to the cap whatever the
# warm start; and a plan that stands still on a straight (accumulated |xte| 0) passes it
# at the first evaluation.
rule: quality_below
threshold: 0.1          # m, accumulated |xte| over the H = 25 plan
