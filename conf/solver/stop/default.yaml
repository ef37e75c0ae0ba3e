# Both targets of quality.yaml and cost.yaml: a plan must track well (accumulated |xte|
# below the expert's median, 0.30 m) AND be near-optimal (cost at most the expert's
# median, 0.134). The standing plan fails the cost target; a plan that trades
# cross-track error for speed fails the quality target.
rule: quality_and_cost
quality_max: 0.30       # m
cost_max: 0.134
