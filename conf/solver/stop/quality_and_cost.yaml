# Both targets of quality.yaml and cost.yaml: a plan must track well (accumulated |xte|
# below the expert's median, 0.30 m) AND be near-optimal (cost at most the expert's
# median, 0.134). The standing plan fails the cost target. Measured in closed loop on the
# training tracks (benchmarks/bench_stop.py, cap 100, k = 5 blocking, previous-solution
# start): 59.5 evaluations per step vs 50.3 for cost.yaml at the same laps and |xte|
# (0.026-0.029 m vs 0.027-0.030 m): the quality half adds evaluations, not tracking.
rule: quality_and_cost
quality_max: 0.30       # m
cost_max: 0.134
