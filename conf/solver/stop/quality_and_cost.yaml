# Both targets of quality.yaml and cost.yaml (the standing plan fails the cost target)
rule: quality_and_cost
quality_max: 0.21       # m
cost_max: 0.453
