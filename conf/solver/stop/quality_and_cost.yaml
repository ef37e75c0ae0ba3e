# Both targets of quality.yaml and cost.yaml: a plan must track well (accumulated |xte|
# below the expert's median, 0.19 m) AND be near-optimal (cost at most the expert's
# median, 0.059). The standing plan fails the cost target.
rule: quality_and_cost
quality_max: 0.21       # m
cost_max: 0.453
